"""The session recorder: every key of a session into one Rerun recording.

    recorder.py   the process: subscriptions, decoding, counts, signals, the logging loop
    columns.py    the Sink the views draw on: rows buffered per entity, sent as columns
    geometry.py   quaternions, planar frames, the NAO's link shapes from its MJCF
    scene.py      floor and obstacles (static), the blueprint
    robots.py     ground truth per tick: links, CoM trail, placed soles, sight, areas
    plans.py      each agent's plan (footsteps, ZMP, predicted CoM), anchored in the world
    series.py     time series of the agents' status
    logs.py       the text log: episode events, QP fallbacks, liveliness, bad payloads

Every module draws on the `Sink` it is given (which buffers rows and sends them to a
`rerun.RecordingStream` in batches) and never touches Zenoh: the recorder decodes and
dispatches, the drawing modules only draw.
"""
