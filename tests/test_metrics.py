import pytest
import torch

from skilllib.train.metrics import MetricSums


def _stacked(x, y):
    return {"sum": x.sum(dim=1), "max": (x[:, :, None] * y).amax(dim=(1, 2))}


def test_deferred_metrics_equal_the_eager_ones_and_count_each_step():
    g = torch.Generator().manual_seed(0)
    steps = [(torch.randn(5, generator=g), torch.randn(5, 1, generator=g)) for _ in range(7)]
    sums = MetricSums()
    for x, y in steps:
        sums.defer(_stacked, x, y)
        sums.add("plain", x[0])
    assert sums.counts == {"plain": 7, "sum": 7, "max": 7}
    means = sums.means()
    assert means["sum"] == pytest.approx(sum(float(x.sum()) for x, _ in steps) / 7, rel=1e-6)
    assert means["max"] == pytest.approx(
        sum(float((x[:, None] * y).max()) for x, y in steps) / 7, rel=1e-6)
    assert means["plain"] == pytest.approx(sum(float(x[0]) for x, _ in steps) / 7, rel=1e-6)
    # what a checkpoint stores holds the deferred steps; clear drops them
    state = sums.state()
    assert state["counts"]["sum"] == 7
    restored = MetricSums()
    restored.load(state)
    assert restored.means() == pytest.approx(means)
    sums.defer(_stacked, *steps[0])
    sums.clear()
    assert sums.means() == {} and sums.counts == {}


def test_deferred_steps_are_summed_once_many_are_pending(monkeypatch):
    monkeypatch.setattr(MetricSums, "CONSOLIDATE", 4)
    sums = MetricSums()
    for i in range(9):
        sums.defer(_stacked, torch.full((2,), float(i)), torch.ones(2, 1))
    assert sums._n_deferred == 1  # two batches of four were summed as they filled
    assert sums.means()["sum"] == pytest.approx(2 * sum(range(9)) / 9)
