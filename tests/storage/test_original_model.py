"""The original authors' checkpoint + lut_model/ → one bundle (fixtures in their format)."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from jaxrisk.cli import main  # noqa: E402
from jaxrisk.core.prior import MISSING_PAIR, NO_REASON  # noqa: E402
from jaxrisk.storage.bundles import bundle_prior, load_bundle  # noqa: E402
from jaxrisk.storage.original import import_original  # noqa: E402
from tests.torch_reference import TorchRiskField  # noqa: E402

C = 16
NAMES = ["cup", "knife", "laptop", "person"]  # their ids are the sorted names


def _json(path, doc):
    path.write_text(json.dumps(doc))


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    root = tmp_path_factory.mktemp("original")
    torch.manual_seed(0)
    net = TorchRiskField(features=C, heads=2, layers=1, projection=8, hidden=8, controls=6).eval()
    torch.save({"model": net.state_dict(), "cfg": {"model": {"num_heads": 2}}}, root / "best.pt")
    lut = root / "lut_model"
    (lut / "object_lut").mkdir(parents=True)
    (lut / "pair_lut").mkdir()
    rng = np.random.default_rng(0)
    name2id = {n: i for i, n in enumerate(NAMES)}
    np.save(lut / "object_lut" / "prototypes.npy", rng.normal(size=(12, C)).astype(np.float32))
    np.save(lut / "object_lut" / "proto_obj_ids.npy", np.repeat(np.arange(4), 3).astype(np.int64))
    _json(lut / "object_lut" / "name2id.json", name2id)
    (lut / "object_lut" / "index.faiss").write_bytes(b"\x00faiss")  # not needed: ignored
    _json(lut / "pair_lut" / "name2id.json", {**name2id, "zebra": 4})  # one name we lack
    _json(
        lut / "pair_lut" / "meta.json",
        {
            "symmetric": True,
            "conflict_policy": "mean",
            "reasons": ["electrical damage", "spill"],
            "reason_palette": {"electrical damage": [255, 0, 0], "spill": [0, 0, 255]},
        },
    )
    table = {
        "2,0": {"risk": 0.0, "reason": "spill"},  # scene laptop, held cup
        "0,2": {"risk": 0.25, "reason": "electrical damage"},  # scene cup, held laptop
        "3,1": {"risk": 0.5, "reason": "cut"},  # rating 3 with a reason: kept
        "2,1": {"risk": 0.75, "reason": ""},  # rated, no reason
        "4,0": {"risk": 0.0, "reason": "trampling"},  # zebra: skipped
    }
    _json(lut / "pair_lut" / "pair_lut.json", table)
    _json(lut / "config.json", {"tau": 0.7, "temperature": 15.0})
    return root, net


def test_import_keeps_their_conventions(original):
    root, net = original
    bundle, prior, report = import_original(root / "best.pt", root / "lut_model")
    assert bundle.categories == tuple(NAMES)
    assert (prior.tau, prior.temperature) == (0.7, 15.0)
    assert report["skipped"] == 1 and report["pairs"] == 4 and report["prototypes"] == 12
    lut = bundle.risk_lut
    assert lut.pair("cup", "laptop") == (0.0, "spill")  # "a,b" = (scene a, held b)
    assert lut.pair("laptop", "cup") == (0.25, "electrical damage")
    assert lut.pair("knife", "person") == (0.5, "cut")  # exactly 0.5 is a rating, not a gap
    assert lut.pair("knife", "laptop") == (0.75, None)
    p, r = np.asarray(lut.p_safe), np.asarray(lut.reason)
    assert r[1, 2] == NO_REASON and r[0, 3] == MISSING_PAIR and p[0, 3] == 0.5
    assert lut.palette[:2] == ((255, 0, 0), (0, 0, 255)) and len(lut.palette) == 3
    a = np.random.default_rng(1).normal(size=(5, C)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.tensor(a), torch.tensor(a[::-1].copy())).numpy()
    np.testing.assert_allclose(np.asarray(bundle.model(a, a[::-1])), ref, rtol=1e-5, atol=1e-6)


def test_cli_import_and_info(original, tmp_path, capsys):
    root, _ = original
    out = tmp_path / "B"
    argv = ["bundle", "import-original", "--checkpoint", str(root / "best.pt")]
    argv += ["--lut-model", str(root / "lut_model"), "--out", str(out)]
    assert main(argv) == 0
    assert "4 categories, 12 prototypes" in capsys.readouterr().out
    bundle = load_bundle(out)
    assert bundle.risk_lut.palette[1] == (0, 0, 255)
    assert bundle_prior(out).tau == 0.7
    assert main(["bundle", "info", str(out)]) == 0
    assert "tau = 0.7" in capsys.readouterr().out
    assert main(argv) == 2  # exists: explicit --overwrite
    assert "exists" in capsys.readouterr().err
    bad = ["bundle", "import-original", "--checkpoint", str(root / "best.pt")]
    assert main([*bad, "--lut-model", str(tmp_path), "--out", str(tmp_path / "C")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: lut_model: missing") and err.count("\n") == 1
