"""Camera geometry with real offscreen rendering: centre, shift, depth, segmentation."""

import numpy as np
import pytest

from lettuce_mj.sim.camera import CameraRenderer
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.scene import Marker, marker_scene

MARKER = (300.0, 400.0)  # the conftest marker, mm


def _marker_centroid(segmentation):
    rows, cols = np.nonzero(segmentation == 0)
    assert rows.size > 0, "marker not visible"
    # pixel centres sit at index + 0.5 in the intrinsics' convention
    return np.array([cols.mean() + 0.5, rows.mean() + 0.5])


def test_object_under_camera_is_at_image_centre(make_gantry):
    gantry = make_gantry(channels=("segmentation",), gray_size=(128, 128))
    segmentation = gantry.render_at(*MARKER).images["segmentation"][0]
    np.testing.assert_allclose(_marker_centroid(segmentation), [64.0, 64.0], atol=0.5)


@pytest.mark.parametrize("shift_mm", [(40.0, 0.0), (0.0, -60.0), (-30.0, 25.0)])
def test_camera_shift_moves_object_by_intrinsic_prediction(make_gantry, one_marker_scene, shift_mm):
    size = (128, 128)
    gantry = make_gantry(channels=("segmentation",), gray_size=size)
    camera_mm = np.add(MARKER, shift_mm)
    segmentation = gantry.render_at(*camera_mm).images["segmentation"][0]
    intrinsics = gantry.camera.intrinsics(*size)
    marker_top_mm = 10.0  # segmentation centroid is dominated by the cylinder's top face
    height_mm = one_marker_scene.camera_height_m * 1000 - marker_top_mm
    expected = intrinsics.bed_to_pixel(np.array(MARKER), camera_mm, height_mm)
    np.testing.assert_allclose(_marker_centroid(segmentation), expected, atol=1.0)


def test_depth_of_bare_bed_equals_camera_height(make_gantry, one_marker_scene):
    gantry = make_gantry(channels=("depth",))
    depth = gantry.render_at(600.0, 100.0).images["depth"][0]
    assert depth.dtype == np.float32
    np.testing.assert_allclose(depth, one_marker_scene.camera_height_m, atol=0.001)


def test_segmentation_labels_object_pixels_and_background(make_gantry):
    gantry = make_gantry(channels=("segmentation", "depth"))
    sample = gantry.render_at(*MARKER)
    segmentation, depth = sample.images["segmentation"][0], sample.images["depth"][0]
    assert set(np.unique(segmentation)) == {-1, 0}
    # the marker's pixels are exactly those nearer than the bed
    np.testing.assert_array_equal(segmentation == 0, depth < 0.4 - 0.005)


def test_two_objects_get_their_own_ids():
    scene = marker_scene([Marker(200.0, 200.0), Marker(260.0, 200.0, rgba=(0.9, 0.1, 0.1, 1))])
    with Gantry(scene, GantryConfig(channels=("segmentation",))) as gantry:
        labels = gantry.render_at(230.0, 200.0).images["segmentation"][0]
    assert set(np.unique(labels)) == {-1, 0, 1}
    left, right = np.nonzero(labels == 0)[1].mean(), np.nonzero(labels == 1)[1].mean()
    assert left < right  # world +x is image right


def test_intrinsics_match_fovy():
    scene = marker_scene([])
    with CameraRenderer(scene) as camera:
        intrinsics = camera.intrinsics(64, 64)
    assert intrinsics.fovy_deg == pytest.approx(45.0)
    assert intrinsics.focal_px == pytest.approx(32 / np.tan(np.radians(22.5)))


def test_image_formats_and_sizes(make_gantry):
    gantry = make_gantry(channels=("gray", "rgb"), gray_size=(48, 80), rgb_size=(120, 160))
    sample = gantry.render_at(100.0, 100.0)
    assert sample.gray.shape == (1, 48, 80) and sample.gray.dtype == np.uint8
    assert sample.images["rgb"].shape == (1, 120, 160, 3) and sample.images["rgb"].dtype == np.uint8


def test_image_larger_than_offscreen_buffer_is_rejected(make_gantry):
    gantry = make_gantry(gray_size=(2048, 2048))
    with pytest.raises(ValueError, match="offscreen buffer"):
        gantry.render_at(100.0, 100.0)
