"""The results store's one merge with chunks of different mesh counts (an optimisation or a study that
varies n_planets): every per-mesh axis is padded with NaN, whichever axis holds the meshes."""

from __future__ import annotations

import numpy as np
import pandas as pd

from herringbone.results.store import ResultsDir


def test_merge_pads_meshes_on_every_axis(tmp_path):
    store = ResultsDir(tmp_path)
    three, four = 12, 16                            # half-meshes of three and four planets
    for index, (variants, m) in enumerate((([0, 1], three), ([2], four))):
        n = len(variants)
        store.write_chunk(index, pd.DataFrame({"variant": variants, "status": ["ok"] * n}),
                          {"variant": np.array(variants), "poincare_defl_um": np.ones((n, 5, m)),
                           "harmonics_um": np.ones((n, m, 8, 4))})
    merged = store.merge_chunks()
    assert merged.arrays["poincare_defl_um"].shape == (3, 5, four)
    assert merged.arrays["harmonics_um"].shape == (3, four, 8, 4)
    assert np.isnan(merged.arrays["poincare_defl_um"][:2, :, three:]).all()
    assert (merged.arrays["poincare_defl_um"][2] == 1).all()
    assert (merged.arrays["harmonics_um"][:2, :three] == 1).all()
