"""atlas_sen.vision: image-based navigation on rendered camera images (no ROS).

- ``craters``: ``ImageAbsNav``, craters detected in a crater-camera image by their shadow
  and lit crescent along the Sun's image direction, fitted by a rim circle and matched to
  the catalogue, returned as the performance model's ``CraterFix`` (atlas_sen.absnav);
- ``features``: ``ImageVo``, corners tracked frame to frame in the RelNav camera's images
  (OpenCV KLT) with outliers rejected on the epipolar constraint of the known rotation,
  the performance model's key-frame policy and two-point solver, returned as its
  ``VoResult`` (atlas_sen.relnav);
- ``evaluate``: the rendered descents of the tests and the figures of docs/IMAGES.md
  (``python -m atlas_sen.vision.evaluate``).

Imports numpy, OpenCV (cv2) and atlas_sen's geometry, params, catalogue, renderer (the
scenes of ``evaluate``) and the two performance models whose results and kernels it
shares; nothing of ROS, atlas_io or atlas_sim. See docs/IMAGES.md.
"""
