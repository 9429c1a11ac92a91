import numpy as np
import pytest

from skilllib.latents import (
    LatentTable,
    check_latent,
    is_latent,
    path,
    primitive,
    sample_latent,
    sample_latents,
    transition,
)


def test_primitive_is_one_hot():
    np.testing.assert_array_equal(primitive(2, 4), [0, 0, 1, 0])
    assert primitive(0, 3).dtype == np.float32


def test_transition_by_hand():
    np.testing.assert_allclose(transition(0, 2, 1, 4, 3), [0.75, 0.0, 0.25])
    np.testing.assert_allclose(transition(0, 2, 3, 10, 4), [0.7, 0.0, 0.3, 0.0], atol=1e-7)
    np.testing.assert_array_equal(transition(1, 3, 0, 10, 4), primitive(1, 4))
    np.testing.assert_array_equal(transition(1, 3, 10, 10, 4), primitive(3, 4))
    np.testing.assert_array_equal(transition(2, 2, 5, 10, 4), primitive(2, 4))


def test_path_matrix():
    p = path(3, 0, 4, 4)
    assert p.shape == (5, 4) and p.dtype == np.float32
    np.testing.assert_allclose(p[:, 0], [0, 0.25, 0.5, 0.75, 1])
    np.testing.assert_allclose(p[:, 3], [1, 0.75, 0.5, 0.25, 0])
    np.testing.assert_array_equal(p[:, 1:3], 0)
    check_latent(p, 4)


@pytest.mark.parametrize(
    "args", [(4, 4), (-1, 4), (0, 1), (1.5, 4)]
)
def test_primitive_rejects_bad_index(args):
    with pytest.raises(ValueError):
        primitive(*args)


def test_transition_rejects_bad_k():
    with pytest.raises(ValueError, match="k=11"):
        transition(0, 1, 11, 10, 4)
    with pytest.raises(ValueError, match="K must"):
        transition(0, 1, 0, 0, 4)


def test_sample_latent_distribution():
    rng = np.random.default_rng(0)
    zs = np.stack([sample_latent(rng, 4, 0.5, (0.25, 0.5, 0.75)) for _ in range(4000)])
    check_latent(zs, 4)
    transitional = (zs.max(axis=1) < 1).mean()
    assert 0.45 < transitional < 0.55
    values = set(np.round(zs[zs.max(axis=1) < 1].max(axis=1), 4))
    assert values == {0.75, 0.5}
    primitives = zs[zs.max(axis=1) == 1]
    counts = np.bincount(primitives.argmax(axis=1), minlength=4) / len(primitives)
    assert np.all(np.abs(counts - 0.25) < 0.04)


def test_sample_latent_diayn_is_one_hot():
    rng = np.random.default_rng(1)
    zs = np.stack([sample_latent(rng, 3, 0.0) for _ in range(200)])
    assert np.all(zs.max(axis=1) == 1)


def test_sample_latents_batched():
    rng = np.random.default_rng(0)
    zs = sample_latents(rng, 5000, 4, 0.5, (0.25, 0.75))
    assert zs.shape == (5000, 4) and zs.dtype == np.float32
    check_latent(zs, 4)
    mixed = zs[zs.max(axis=1) < 1]
    assert 0.45 < len(mixed) / len(zs) < 0.55
    assert set(np.round(np.sort(mixed, axis=1)[:, -2:].ravel(), 4)) == {0.25, 0.75}
    assert np.all(sample_latents(rng, 100, 4, 0.0).max(axis=1) == 1)


def test_latent_table_holds_what_sample_latent_draws():
    rng = np.random.default_rng(3)
    mixes = (0.25, 0.5, 0.75)
    table = LatentTable(4, 0.5, mixes)
    assert table.latents.shape == (4 + 4 * 3 * 3, 4) and table.latents.dtype == np.float32
    check_latent(table.latents, 4)
    rows = {tuple(z) for z in table.latents}
    # (i, j, m) is (j, i, 1 - m): each of the 6 unordered pairs has 3 distinct latents
    assert len(rows) == 4 + 6 * 3
    # every latent sample_latent draws is a row of the table, to the bit
    assert all(tuple(sample_latent(rng, 4, 0.5, mixes)) in rows for _ in range(300))


@pytest.mark.parametrize("p", [0.0, 0.3, 1.0])
def test_latent_table_row_frequencies(p):
    table = LatentTable(3, p, (0.2, 0.6))
    counts = np.bincount(table.rows(np.random.default_rng(0).random(200_000)),
                         minlength=len(table.latents)) / 200_000
    expected = np.r_[np.full(3, (1 - p) / 3), np.full(table.n_transitional,
                                                      p / table.n_transitional)]
    np.testing.assert_allclose(counts, expected, atol=0.005)
    assert np.all(counts[expected == 0] == 0)  # a row of probability 0 is never picked
    # the edges of [0, 1): the first row with any probability, and the last row
    assert table.rows(np.array([0.0]))[0] == (0 if p < 1 else 3)
    assert table.rows(np.array([np.nextafter(1.0, 0.0)]))[0] == (len(table.latents) - 1
                                                                   if p > 0 else 2)


def test_latent_table_decodes_rows_when_too_large_to_build(monkeypatch):
    table = LatentTable(5, 0.6, (0.1, 0.5))
    np.testing.assert_array_equal(table.decode(np.arange(table.n_rows)), table.latents)
    monkeypatch.setattr(LatentTable, "MAX_FLOATS", 0)
    large = LatentTable(5, 0.6, (0.1, 0.5))
    assert large.latents is None  # not built: every draw decodes its rows
    np.testing.assert_array_equal(large.draw(np.random.default_rng(2), 1000),
                                  table.draw(np.random.default_rng(2), 1000))
    many = LatentTable(300, 0.5)  # 80 M floats as a table
    z = many.draw(np.random.default_rng(0), 4000)
    check_latent(z, 300)
    assert 0.45 < np.mean(z.max(axis=1) < 1) < 0.55


def test_latent_table_bad_arguments():
    for args in [(1, 0.5), (4, 1.5), (4, -0.1)]:
        with pytest.raises(ValueError, match=r"n|p_transition"):
            LatentTable(*args)
    with pytest.raises(ValueError, match="mix"):
        LatentTable(4, 0.5, (0.5, 1.0))


@pytest.mark.parametrize("mixes", [(0.0,), (1.0,), (0.5, 1.2), ()])
def test_bad_mixes(mixes):
    with pytest.raises(ValueError):
        sample_latent(np.random.default_rng(0), 4, 0.5, mixes)


@pytest.mark.parametrize(
    "z",
    [
        [0.5, 0.25, 0.25, 0.0],  # three non-zero entries
        [0.5, 0.6, 0.0, 0.0],  # sums to 1.1
        [1.2, -0.2, 0.0, 0.0],  # negative
        [np.nan, 1.0, 0.0, 0.0],
    ],
)
def test_invalid_latents(z):
    assert not is_latent(np.asarray(z, np.float32), 4)
    with pytest.raises(ValueError):
        check_latent(np.asarray(z, np.float32), 4)


def test_valid_latent_and_wrong_size():
    assert is_latent(np.asarray([0.3, 0.7, 0, 0], np.float32), 4)
    assert not is_latent(np.asarray([0.3, 0.7], np.float32), 4)
    assert not is_latent(np.asarray([0, 1, 0, 0]), 4)  # integers are not latents
