"""Write the exact-EMD fixture checked by crates/tactalign-models/tests/emd.rs.

    python scripts/make_emd_fixture.py crates/tactalign-models/tests/fixtures/emd_pot.json

Seeded point sets (uniform weights) in 2, 16 and 128 dimensions, of equal and of
unequal sizes, with POT's exact W1 (`ot.emd2` on the `metric='euclidean'` cost
matrix). Needs `pot` (checked with POT 0.9.7); CI does not run it, the fixture is
committed.
"""

import json
import sys

import numpy as np
import ot


def case(rng, n, dim, shift, m=None):
    m = n if m is None else m
    a = rng.normal(size=(n, dim)).astype(np.float32)
    b = (rng.normal(size=(m, dim)) * 1.5 + shift).astype(np.float32)
    cost = ot.dist(a.astype(np.float64), b.astype(np.float64), metric="euclidean")
    wa, wb = np.full(n, 1.0 / n), np.full(m, 1.0 / m)
    return {"dim": dim, "a": a.ravel().tolist(), "b": b.ravel().tolist(), "emd": float(ot.emd2(wa, wb, cost))}


if __name__ == "__main__":
    rng = np.random.default_rng(0)
    cases = [case(rng, 50, 2, 0.5), case(rng, 80, 16, 0.2), case(rng, 40, 128, 0.0), case(rng, 7, 3, 3.0)]
    cases += [case(rng, 60, 2, 0.3, m=45), case(rng, 30, 16, 0.1, m=70), case(rng, 1, 4, 1.0, m=9)]
    with open(sys.argv[1], "w") as f:
        json.dump({"pot_version": ot.__version__, "cases": cases}, f)
