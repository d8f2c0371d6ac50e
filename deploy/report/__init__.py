"""Figures of a finished run, drawn from what `pursuit run` leaves in its directory.

    run_data    reads DIR/summary.json, DIR/tracks.npz, DIR/scenario.toml (clear errors)
    footsteps   where a sole stood still: the footsteps of a sole track
    plotting    matplotlib on the Agg backend, the robots' colours
    topdown     the top-down figure (the paper's Figs. 7-10)
    timeplots   distance, commanded v and omega over time
    comparison  two runs' top-down paths overlaid (Fig. 8)

matplotlib is an optional extra (`pip install '.[report]'`); only `plotting` imports it,
and only when a figure is drawn.
"""
