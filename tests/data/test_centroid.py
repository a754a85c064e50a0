"""``data.centroid``: ``label`` (the file's veh_loc_2d) and ``projected_center`` agree on simgen labels."""
import numpy as np

from centerloc3d.data.sample import sample_from_labels
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration


def test_label_and_projected_center_agree_on_generated_frames(tiny_dataset):
    layout = DatasetLayout(tiny_dataset)
    ids = layout.annotation_ids()
    assert ids
    worst, near = 0.0, 0.0
    for iid in ids:
        ann = read_annotation(layout.annotation(iid))
        cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
        image = np.zeros((ann.size[1], ann.size[0], 3), np.uint8)
        label = sample_from_labels(image, cam.P, ann.objects, iid, centroid="label")
        projected = sample_from_labels(image, cam.P, ann.objects, iid, centroid="projected_center")
        if len(label):
            worst = max(worst, float(np.abs(label.centroid2d - projected.centroid2d).max()))
            near = max(near, float(np.abs(label.vertex2d.mean(1) - projected.centroid2d).max()))
            # and back-projecting the file's veh_loc_2d at h / 2 gives the 3D centre (the official scripts' use of it)
            back = cam.backproject(label.centroid2d, label.dims[:, 2] / 2)
            np.testing.assert_allclose(back[:, :2], label.center3d[:, :2], atol=2e-3)
    # the file keeps 4 decimals of a pixel; the calibration XML round trip adds less than 1e-6 px
    assert worst < 5e-5 + 1e-6, worst
    assert near > 0.1  # the mean of the projected vertices is another point (what simgen wrote before)
