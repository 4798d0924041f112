"""The live window (`taichi-sph view`): a GGUI front end on the same Scene as headless runs.

app.py runs the frame loop; controls.py is the panel and the keys; pointer.py turns the mouse into
forcing or camera moves; camera.py orbits the 3D view and casts the ray through the cursor;
overlay.py draws the mouse's ring; pacing.py picks the solver steps per frame; recording.py writes
what the window shows to an MP4. Its inputs are recorded and played back headless by ../replay.py.
"""
