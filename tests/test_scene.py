"""Scene bookkeeping: object labels per geom and the compiled-model fingerprint."""

import numpy as np

from lettuce_mj.sim.scene import Marker, marker_scene, placeholder_scene


def test_markers_label_their_geoms_in_order():
    scene = marker_scene([Marker(100.0, 100.0), Marker(200.0, 200.0), Marker(300.0, 300.0)])
    labelled = scene.object_of_geom[scene.object_of_geom >= 0]
    assert sorted(set(labelled.tolist())) == [0, 1, 2]
    assert scene.object_names == ["marker_0", "marker_1", "marker_2"]


def test_placeholder_scene_has_two_labelled_markers():
    scene = placeholder_scene()
    assert scene.object_names == ["marker_0", "marker_1"]
    assert np.count_nonzero(scene.object_of_geom >= 0) == 2


def test_fingerprint_is_stable_and_tracks_the_model():
    markers = [Marker(100.0, 100.0)]
    assert marker_scene(markers).fingerprint() == marker_scene(markers).fingerprint()
    assert marker_scene(markers).fingerprint() != marker_scene(markers, camera_height_m=0.3).fingerprint()
    assert marker_scene(markers).fingerprint() != marker_scene([Marker(100.0, 101.0)]).fingerprint()
