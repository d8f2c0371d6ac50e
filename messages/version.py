"""The schema version, shared by the codec (written into every payload) and the key layout
(a verbatim ``@v<N>`` chunk), so that processes of incompatible builds neither decode nor
even receive each other's traffic."""

SCHEMA_VERSION = 2
