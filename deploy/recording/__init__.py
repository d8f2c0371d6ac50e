"""The session recorder: every key of a session into one Rerun recording.

    recorder.py   the process: subscriptions, decoding, counts, signals, the logging loop
    geometry.py   quaternions, planar frames, the NAO's link shapes from its MJCF
    scene.py      floor and obstacles (static), the blueprint
    robots.py     ground truth per tick: links, CoM trail, placed soles, sight, areas
    plans.py      each agent's plan (footsteps, ZMP, predicted CoM), anchored in the world
    series.py     time series of the agents' status
    logs.py       the text log: episode events, QP fallbacks, liveliness, bad payloads

Every module draws on a `rerun.RecordingStream` it is given and never touches Zenoh: the
recorder decodes and dispatches, the drawing modules only draw.
"""
