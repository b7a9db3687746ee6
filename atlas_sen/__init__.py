"""atlas_sen: sensor models of the atlas lunar-descent simulator.

Pure models (numpy only): imu, star_tracker, crater_catalogue + absnav (crater AbsNav),
relnav (features + two-point visual odometry), hda (lidar safe-site selection), ranging
(radar / laser altimeters, Doppler radar), lcns (navigation constellation receiver),
geometry (pose, mounts, pinhole camera); render (the cameras' rendered images, not
flown yet). The adapter is atlas_sen.module.SenModule;
parameters in atlas_sen.params; timings in atlas_sen.bench.
"""
