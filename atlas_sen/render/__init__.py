"""atlas_sen.render: rendered mono images of the navigation cameras (no ROS).

- ``surface``: the local height field of one image (catalogued craters as bowls with a
  raised rim and ejecta flank, finer fractal relief keyed on the seed and the Moon-fixed
  position) on a grid whose spacing follows the ground sample distance;
- ``raycast``: the kernels: pixel rays intersected with the height field's triangles,
  Sun shadows by a sweep along the Sun's azimuth, Lommel-Seeliger shading, the bare sphere
  beyond the grid, black sky;
- ``camera``: ``CameraRenderer``, the pinhole camera that chooses the grid of each view and
  renders a uint8 image (rows along +y_C, columns along +x_C, as atlas_sen.geometry).

Imports numpy, atlas_core (jit, frames) and atlas_sen's geometry, params and catalogue;
nothing of ROS, atlas_io or atlas_sim. See docs/RENDERING.md.
"""
