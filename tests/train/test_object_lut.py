"""The object LUT by k-means: k centroids per category, fewer for small ones, none for none."""

import numpy as np

from jaxrisk.train.object_lut import build_object_lut

NAMES = ("solo cup", "laptop", "table")


def test_object_lut_kmeans_and_small_categories(rng):
    feats = {
        "solo cup": rng.normal(size=(40, 8)) + 5 * np.eye(8)[0],
        "laptop": rng.normal(size=(3, 8)) + 5 * np.eye(8)[1],
    }
    lut, notes = build_object_lut(feats, NAMES, k=5, seed=0)
    cat = np.asarray(lut.category)
    assert (cat == 0).sum() == 5 and (cat == 1).sum() == 3 and (cat == 2).sum() == 0
    np.testing.assert_allclose(np.linalg.norm(np.asarray(lut.centroids), axis=1), 1.0, rtol=1e-5)
    assert "3 distinct samples < k = 5" in notes["laptop"] and "no samples" in notes["table"]
    x = feats["solo cup"][:1] / np.linalg.norm(feats["solo cup"][:1])
    assert int(np.argmax(np.asarray(lut.centroids) @ x[0])) in np.nonzero(cat == 0)[0]
