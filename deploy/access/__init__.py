"""Authentication and access control of a session's Zenoh traffic: who may do what
(rules), the files that say so (credentials), the certificates of mutual TLS."""
