"""The session recorder: every key of a session into one Rerun recording.

    recorder.py   the process: subscriptions, decoding, counts, signals, the logging loop
    columns.py    the Sink the views draw on: rows buffered per entity, sent as columns
    geometry.py   quaternions, planar frames, the NAO's link shapes from its MJCF
    live.py       live viewing: a viewer's URL, spawning one, the file and viewer sinks
    scene.py      floor, obstacles, the episode's text (static), the blueprint and its camera
    style.py      each robot's colour, styles logged once per entity
    robots.py     ground truth per tick: links, CoM trail, placed soles, sight, areas
    plans.py      each agent's plan (footsteps, ZMP, predicted CoM), anchored in the world
    series.py     time series of the agents' status, in their robots' colours
    logs.py       the text log: episode events, QP fallbacks, liveliness, bad payloads

The drawing modules draw on the `Sink` they are given (which buffers rows and sends them to a
`rerun.RecordingStream` in batches) and never touches Zenoh: the recorder decodes and
dispatches, the drawing modules only draw.
"""
