"""The extension registries of the core: metric protocols (`register_protocol`) and datasets (`register_dataset`)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import spherekit as sk
from spherekit.data import dataset_spec, get_dataset, list_datasets, register_dataset
from spherekit.data import registry as data_registry
from spherekit.errors import InputError, InputTypeError
from spherekit.metrics import PROTOCOLS, FlowMetricAccumulator, Protocol, flow_metrics, list_protocols, register_protocol
from spherekit.metrics import protocols as protocols_module

H, W = 8, 16


@pytest.fixture
def lab_protocol():
    """A protocol registered as "lab-deg" for the test, removed afterwards."""
    p = Protocol(name="lab-deg", unit="deg", aggregation="images", area_weighted=True, regions=("all", "poles"))
    yield register_protocol(p)
    protocols_module._REGISTRY.pop("lab-deg", None)


def _flows(n: int = 2):
    rng = np.random.default_rng(0)
    gt = rng.normal(0, 2, (n, 2, H, W)).astype(np.float32)
    return gt + rng.normal(0, 0.5, gt.shape).astype(np.float32), gt


def test_a_registered_protocol_works_by_name_in_flow_metrics_and_the_accumulator(lab_protocol):
    pred, gt = _flows()
    by_name = flow_metrics(pred, gt, protocol="lab-deg")
    assert by_name.protocol == lab_protocol
    assert by_name.values == flow_metrics(pred, gt, protocol=lab_protocol).values
    assert set(by_name.values) == {"all", "poles"}
    acc = FlowMetricAccumulator("lab-deg")
    acc.update(pred[:1], gt[:1])
    acc.update(pred[1:], gt[1:])
    assert acc.compute().values == by_name.values
    assert "lab-deg" in PROTOCOLS and "lab-deg" in list_protocols()
    # and not the default protocol's numbers
    assert by_name.values["all"]["sepe"] != flow_metrics(pred, gt).values["all"]["sepe"]


def test_a_registered_protocol_works_in_spherekit_eval(lab_protocol, tmp_path, capsys):
    from .cli.helpers import run_cli

    pred, gt = _flows(1)
    sk.write_flow(tmp_path / "pred.flo", pred[0])
    sk.write_flow(tmp_path / "gt.flo", gt[0])
    code, out, err = run_cli(capsys, "eval", tmp_path / "pred.flo", tmp_path / "gt.flo", "--protocol", "lab-deg")
    assert code == 0, err
    want = flow_metrics(pred, gt, protocol="lab-deg").values["all"]["sepe"]
    assert "sepe (deg)" in out and f"{want:.4f}" in next(r for r in out.splitlines() if r.startswith("all "))


def test_registering_an_equal_protocol_again_is_a_no_op(lab_protocol):
    again = Protocol(name="lab-deg", unit="deg", aggregation="images", area_weighted=True, regions=("all", "poles"))
    assert register_protocol(again) is again and PROTOCOLS["lab-deg"] == lab_protocol


@pytest.mark.parametrize("protocol, kind, match", [
    (Protocol(name="lab-deg", unit="rad"), InputError, "'lab-deg' is already registered for a different protocol"),
    (Protocol(name="prior"), InputError, "'prior' is already registered"),
    (Protocol(name="Lab Deg"), InputError, "lower case words joined by hyphens"),
    (Protocol(name=""), InputError, "lower case words joined by hyphens"),
    ("lab", InputTypeError, "needs a spherekit.metrics.Protocol, got str"),
])
def test_register_protocol_refuses(lab_protocol, protocol, kind, match):
    before = dict(PROTOCOLS)
    with pytest.raises(kind, match=match):
        register_protocol(protocol)
    assert dict(PROTOCOLS) == before


def test_the_protocol_table_is_read_only():
    with pytest.raises(TypeError):
        PROTOCOLS["mine"] = Protocol(name="mine")  # the view refuses item assignment


# ---------------------------------------------------------------------------------------------- datasets


@pytest.fixture
def scans():
    """A dataset registered as "lab-scans" for the test, removed afterwards."""
    @register_dataset("lab-scans", description="a test dataset")
    def lab_scans(root, *, split="train", n=3):
        return [{"root": root, "split": split, "i": i} for i in range(n)]

    yield lab_scans
    data_registry._REGISTRY.pop("lab-scans", None)


def test_a_registered_dataset_is_built_by_name(scans, tmp_path):
    ds = get_dataset("lab-scans", tmp_path, split="test", n=2)
    assert ds == [{"root": tmp_path, "split": "test", "i": i} for i in range(2)]
    spec = dataset_spec("lab-scans")
    assert spec.factory is scans and spec.needs_root and spec.description == "a test dataset"
    assert "lab-scans" in list_datasets()
    register_dataset("lab-scans")(scans)          # the same function again (a module imported twice): a no-op


def test_the_builtin_datasets_are_registered():
    pytest.importorskip("torch")
    from spherekit.data import FlowScapeDataset, LayoutError, MPFDataset, SyntheticPanoramaDataset

    ds = get_dataset("synthetic", length=2, size=(16, 32), supersample=1, texture_size=16)
    assert isinstance(ds, SyntheticPanoramaDataset) and len(ds) == 2
    assert dataset_spec("flowscape").factory is FlowScapeDataset and dataset_spec("mpf").factory is MPFDataset
    with pytest.raises(LayoutError, match="MPF"):                    # MPFDataset looked for its files
        get_dataset("mpf", "no-such-folder", scene="City", split="test")


@pytest.mark.parametrize("call, kind, match", [
    (lambda: get_dataset("kitti"), InputError,  # the list also holds what other tests (and the docs) registered
     r"unknown dataset 'kitti'; registered datasets: (.*, )?flowscape, mpf, (.*, )?synthetic"),
    (lambda: get_dataset(3), InputTypeError, "dataset name must be a string, got int"),
    (lambda: get_dataset("flowscape"), InputError, "dataset 'flowscape' needs a root folder"),
    (lambda: get_dataset("synthetic", "data"), InputError, "'synthetic' reads no files, so it takes no root"),
    (lambda: register_dataset("Lab_Scans"), InputError, "lower case words joined by hyphens"),
    (lambda: register_dataset("lab-other")(42), InputTypeError, "needs a class or a function, got int"),
    (lambda: register_dataset("mpf")(lambda root: []), InputError, "'mpf' is already registered for "
                                                                   "spherekit.data.mpf.MPFDataset"),
])
def test_dataset_registry_refuses(call, kind, match):
    before = dict(data_registry._REGISTRY)
    with pytest.raises(kind, match=match):
        call()
    assert data_registry._REGISTRY == before


def test_the_registry_imports_no_dataset_module():
    code = ("import sys, spherekit.data as d; d.list_datasets(); d.dataset_spec('mpf'); "
            "print(sorted(m for m in ('torch', 'spherekit.data.mpf', 'spherekit.data.flowscape', "
            "'spherekit.data.dataset') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
