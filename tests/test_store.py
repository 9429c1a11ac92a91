import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import onnx
import pytest

from skilllib import (
    IntegrityError,
    InvalidInputError,
    InvalidNameError,
    LockTimeoutError,
    ManifestError,
    ModelFormatError,
    ReadOnlyLibraryError,
    SkillLibrary,
    SkillLibraryError,
    VersionNotFoundError,
    pretrained,
)


@pytest.fixture
def library(tmp_path, trained):
    _, exported = trained("pendulum")
    lib = SkillLibrary(tmp_path / "lib")
    lib.publish(exported, "pendulum/lts", aliases=["stable"])
    lib.publish(exported, "pendulum/lts")
    return lib, exported


def _version_dir(lib, name, version):
    return lib.root / name / str(version)


def test_round_trip_equals_in_memory_policy(tmp_path, trained):
    for env in ("pendulum", "cartpole", "halfcheetah"):
        trainer, exported = trained(env)
        lib = SkillLibrary(tmp_path / "rt")
        version = lib.publish(exported, f"{env}/lts")
        skills = lib.load(f"{env}/lts", version)
        rng = np.random.default_rng(0)
        obs = rng.normal(size=(64, skills.obs_dim)).astype(np.float32)
        z = np.stack([skills.latent(i % 4, (i + 1) % 4, i % 11) for i in range(64)])
        got = skills.act(obs, z)
        want = trainer.predict(obs, z)
        if skills.discrete:
            np.testing.assert_array_equal(got, want)
        else:
            np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(skills.discriminate(obs), trainer.discriminate(obs), atol=1e-5)
        # one observation in, one action out; float64 is converted
        single = skills.act(obs[0].astype(np.float64), z[0])
        np.testing.assert_allclose(single, got[0], atol=1e-6)
        assert skills.make_env().spec.max_episode_steps == 250


def test_versions_aliases_manifest(library):
    lib, _ = library
    assert lib.names() == ["pendulum/lts"]
    assert lib.versions("pendulum/lts") == [1, 2]
    assert lib.aliases("pendulum/lts") == {"latest": 2, "stable": 1}
    assert lib.load("pendulum/lts").version == 2
    assert lib.load("pendulum/lts", "stable").version == 1
    lib.set_alias("pendulum/lts", "stable", 2)
    assert lib.resolve("pendulum/lts", "stable") == 2
    manifest = lib.manifest("pendulum/lts", 1)
    assert manifest["schema_version"] == 2 and manifest["version"] == 1
    for entry in manifest["files"].values():
        assert len(entry["sha256"]) == 64 and entry["size"] > 0
    props = {p.key: p.value for p in onnx.load(_version_dir(lib, "pendulum/lts", 1) / "policy.onnx").metadata_props}
    assert props == {"library": "pendulum/lts", "version": "1", "N": "4", "K": "10",
                     "algorithm": "lts", "kind": "skills"}
    assert lib.verify("pendulum/lts", 1)["ok"]


def test_versions_never_reused(library):
    lib, exported = library
    shutil.rmtree(_version_dir(lib, "pendulum/lts", 2))
    assert lib.publish(exported, "pendulum/lts") == 3


@pytest.mark.parametrize("name", ["..", "a/../b", "/abs/x", "a\x00b", "Pendulum", "a b", "a//b",
                                  "x/1", ".hidden", "", "a/b$"])
def test_bad_names(library, name):
    lib, exported = library
    with pytest.raises(InvalidNameError):
        lib.publish(exported, name)
    assert lib.versions("pendulum/lts") == [1, 2]


def test_flipped_byte_is_caught_and_others_still_load(library):
    lib, _ = library
    path = _version_dir(lib, "pendulum/lts", 2) / "policy.onnx"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(IntegrityError, match=r"policy\.onnx"):
        lib.load("pendulum/lts", 2)
    with pytest.raises(IntegrityError):
        lib.verify("pendulum/lts", 2)
    assert lib.verify("pendulum/lts", 1)["ok"]


@pytest.mark.parametrize("content", [b"", "truncated", "random"])
def test_bad_onnx_files_refused_at_publish(library, tmp_path, content):
    lib, exported = library
    bad = tmp_path / "bad"
    shutil.copytree(exported, bad)
    policy = (bad / "policy.onnx").read_bytes()
    if content == "truncated":
        content = policy[: len(policy) // 3]
    elif content == "random":
        content = np.random.default_rng(0).bytes(4096)
    (bad / "policy.onnx").write_bytes(content)
    with pytest.raises(ModelFormatError):
        lib.publish(bad, "pendulum/lts")
    assert lib.versions("pendulum/lts") == [1, 2]
    assert lib.verify("pendulum/lts", 2)["ok"]


def _rehash(lib, name, version, filename, data):
    folder = _version_dir(lib, name, version)
    (folder / filename).write_bytes(data)
    manifest = json.loads((folder / "manifest.json").read_text())
    import hashlib

    manifest["files"][filename] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    (folder / "manifest.json").write_text(json.dumps(manifest))


def test_truncated_onnx_with_matching_hash_is_a_format_error(library):
    lib, _ = library
    data = (_version_dir(lib, "pendulum/lts", 2) / "policy.onnx").read_bytes()
    _rehash(lib, "pendulum/lts", 2, "policy.onnx", data[:200])
    with pytest.raises(ModelFormatError):
        lib.load("pendulum/lts", 2)
    lib.load("pendulum/lts", 1)


def test_external_data_is_refused(library, tmp_path):
    lib, exported = library
    model = onnx.load(f"{exported}/policy.onnx")
    onnx.save(model, tmp_path / "ext.onnx", save_as_external_data=True,
              all_tensors_to_one_file=True, location="weights.bin", size_threshold=0)
    _rehash(lib, "pendulum/lts", 2, "policy.onnx", (tmp_path / "ext.onnx").read_bytes())
    with pytest.raises(ModelFormatError, match="external data"):
        lib.load("pendulum/lts", 2)
    with pytest.raises(ModelFormatError, match="external data"):  # the full ONNX check
        lib.verify("pendulum/lts", 2)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda m: m.pop("feature_dims"), "missing feature_dims"),
        (lambda m: m.update(schema_version=3), "schema_version 3"),
        (lambda m: m["env"].pop("spec"), "records no spec"),
        (lambda m: m["env"]["spec"].update(horizon=0), "horizon must be"),
        (lambda m: m["env"]["spec"].update(colour="red"), "unknown fields colour"),
        (lambda m: m.update(N=5), "N=5"),
        (lambda m: m["env"]["observation_space"].update(shape=[4]), "obs_dim=4"),
        (lambda m: m["env"]["action_space"].update(shape=[2]), "action space"),
    ],
)
def test_bad_manifests(library, edit, match):
    lib, _ = library
    path = _version_dir(lib, "pendulum/lts", 2) / "manifest.json"
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest))
    with pytest.raises(ManifestError, match=match):
        lib.load("pendulum/lts", 2)
    lib.load("pendulum/lts", 1)


def test_export_json_disagreeing_with_onnx_is_refused_at_publish(library, tmp_path):
    lib, exported = library
    bad = tmp_path / "bad"
    shutil.copytree(exported, bad)
    fields = json.loads((bad / "export.json").read_text())
    fields["N"] = 3
    (bad / "export.json").write_text(json.dumps(fields))
    with pytest.raises(ManifestError, match="N=3"):
        lib.publish(bad, "pendulum/lts")
    assert lib.versions("pendulum/lts") == [1, 2]
    assert not (lib.root / ".staging").exists()


@pytest.mark.parametrize(
    "obs, z, match",
    [
        (np.zeros((2, 4), np.float32), None, "3 columns"),
        (np.zeros((2, 1, 3), np.float32), None, "rank"),
        (np.zeros((2, 3), np.int64), None, "floating point"),
        (np.array([[0, np.nan, 0]], np.float32), None, "NaN or inf"),
        (np.array([[0, np.inf, 0]], np.float32), None, "NaN or inf"),
        (np.zeros((2, 3), np.float32), np.array([0.5, 0.6, 0, 0], np.float32), "simplex"),
        (np.zeros((2, 3), np.float32), np.array([1.5, -0.5, 0, 0], np.float32), "simplex"),
        (np.zeros((2, 3), np.float32), np.ones((3, 4), np.float32) / 4, "3 rows"),
        (np.zeros((2, 3), np.float32), np.array([1, 0, 0, 0]), "floating point"),
    ],
)
def test_bad_runtime_inputs(library, obs, z, match):
    lib, _ = library
    skills = lib.load("pendulum/lts", 1)
    z = skills.latent(0) if z is None else z
    with pytest.raises(InvalidInputError, match=match) as info:
        skills.act(obs, z)
    assert "pendulum/lts@1" in str(info.value)


@pytest.mark.parametrize("batch", [1, 2, 16, 17, 300])  # a small z (<= 64 entries) and larger
def test_the_callers_own_latent_is_checked_on_every_path(library, batch):
    """Small latents are checked in Python floats, larger ones in numpy: both refuse the same
    rows, in the same words, and both pass the same valid latents."""
    lib, _ = library
    skills = lib.load("pendulum/lts", 1)
    obs = np.zeros((batch, 3), np.float32)
    z = np.tile(np.array([0.3, 0.7, 0.0, 0.0], np.float32), (batch, 1))
    assert skills.act(obs, z).shape == (batch, 1)
    assert np.array_equal(skills.act(obs, z), skills.act(obs, z.astype(np.float64)))
    for value, match in ((np.nan, "z contains NaN or inf"), (np.inf, "z contains NaN or inf"),
                         (-np.inf, "z contains NaN or inf"), (0.8, f"z row {batch - 1} is off"),
                         (-0.1, f"z row {batch - 1} is off")):
        bad = z.copy()
        bad[-1, 1] = value
        with pytest.raises(InvalidInputError, match=match):
            skills.act(obs, bad)
    huge = z.copy()
    huge[-1, :2] = 3e38  # finite entries whose sum overflows float32, not Python's float
    with pytest.raises(InvalidInputError, match="is off the probability simplex"):
        skills.act(obs, huge)


def test_a_latent_that_passed_is_checked_again_once_its_values_change(library):
    """Small latents whose bytes passed are not checked again; changed in place, or seen as a
    strided view or in another dtype, they are checked (and fed) anew."""
    lib, _ = library
    skills = lib.load("pendulum/lts", 1)
    obs = np.zeros((2, 3), np.float32)
    z = np.array([[0.3, 0.7, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5]], np.float32)
    first = skills.act(obs, z)
    assert np.array_equal(skills.act(obs, z), first)
    z[1, 2] = 0.9  # the same array, off the simplex now
    with pytest.raises(InvalidInputError, match="z row 1 is off"):
        skills.act(obs, z)
    z[1, 2] = 0.5
    wide = np.zeros((2, 8), np.float32)
    wide[:, ::2] = z  # the same values as a strided view: fed as float32 rows of its own
    assert np.array_equal(skills.act(obs, wide[:, ::2]), first)
    assert np.array_equal(skills.act(obs, z[:1]), skills.act(obs, np.repeat(z[:1], 2, 0)))
    with pytest.raises(InvalidInputError, match="has 3 rows but obs has 2"):
        skills.act(obs, np.repeat(z[:1], 3, 0))
    one = np.array([0.0, 1.0, 0.0, 0.0])  # float64, one latent for the whole batch
    assert np.array_equal(skills.act(obs, one), skills.act(obs, skills.latent(1)))
    one[0] = np.nan
    with pytest.raises(InvalidInputError, match="z contains NaN or inf"):
        skills.act(obs, one)


@pytest.mark.parametrize("batch", [1, 7, 64, 300])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_every_non_finite_entry_is_found_wherever_it_lies(library, batch, bad):
    """The finiteness test is one dot product: check it entry by entry, with no warning."""
    lib, _ = library
    skills = lib.load("pendulum/lts", 1)
    z = skills.latent(0)
    obs = np.random.default_rng(0).standard_normal((batch, 3)).astype(np.float32) * 1e30
    skills.act(obs, z)  # huge but finite values are inputs, not overflow
    for row, col in [(0, 0), (batch - 1, 2), (batch // 2, 1)]:
        broken = obs.copy()
        broken[row, col] = bad
        with pytest.raises(InvalidInputError, match="obs contains NaN or inf"):
            skills.act(broken, z)
        with pytest.raises(InvalidInputError, match="obs contains NaN or inf"):
            skills.discriminate(broken)


def test_a_latent_is_checked_once_and_a_writable_one_every_time(library):
    lib, _ = library
    skills = lib.load("pendulum/lts", 1)
    z = skills.latent(0, 1, k=3)
    assert not z.flags.writeable  # so its checked rows cannot go stale
    obs = np.zeros((5, 3), np.float32)
    first = skills.act(obs, z)
    assert skills._z(z, 5) is skills._z(z, 5)  # the checked rows, reused
    np.testing.assert_array_equal(skills.act(obs, z.copy()), first)
    mine = z.copy()  # writable: checked on every call
    skills.act(obs, mine)
    mine[0] = 2.0
    with pytest.raises(InvalidInputError, match="simplex"):
        skills.act(obs, mine)
    z.setflags(write=True)  # made writable again: checked again, not taken from the cache
    z[0] = 2.0
    with pytest.raises(InvalidInputError, match="simplex"):
        skills.act(obs, z)


def test_missing_version_and_alias(library):
    lib, _ = library
    with pytest.raises(VersionNotFoundError, match="no version 9"):
        lib.load("pendulum/lts", 9)
    with pytest.raises(VersionNotFoundError, match="no alias 'best'"):
        lib.load("pendulum/lts", "best")
    with pytest.raises(VersionNotFoundError, match="no library named 'cartpole/lts'"):
        lib.load("cartpole/lts")
    with pytest.raises(VersionNotFoundError):
        lib.set_alias("pendulum/lts", "best", 7)


def test_lock_timeout(library):
    lib, exported = library
    impatient = SkillLibrary(lib.root, lock_timeout=0.2)
    with lib._locked():
        start = time.monotonic()
        with pytest.raises(LockTimeoutError, match=r"within 0\.2 s"):
            impatient.publish(exported, "pendulum/lts")
        assert time.monotonic() - start < 2
    assert lib.versions("pendulum/lts") == [1, 2]


def test_pretrained_is_read_only(library):
    _, exported = library
    lib = pretrained()
    assert lib.read_only
    with pytest.raises(ReadOnlyLibraryError):
        lib.publish(exported, "pendulum/lts")
    shipped = sorted(str(p.parent.relative_to(lib.root)) for p in lib.root.glob("*/*/aliases.json"))
    assert lib.names() == shipped
    downstream = [n for n in shipped if "downstream" in lib.manifest(n)]
    # 6 envs (the paper's five and hopper) x (lts, diayn) x (skills, master), a recipe
    # variant (cartpole/lts-spread and its master), and the downstream masters
    assert len(shipped) - len(downstream) == 26
    assert all(n.endswith("-master") for n in downstream)


def test_copy_from_promotes_a_version_with_its_figures(library, tmp_path):
    lib, _ = library
    target = SkillLibrary(tmp_path / "main")
    assert target.copy_from(lib, "pendulum/lts@stable", aliases=["promoted"]) == 1
    assert target.copy_from(lib, "pendulum/lts") == 2  # latest
    copied, source = target.manifest("pendulum/lts", 1), lib.manifest("pendulum/lts", 1)
    drop = {"created", "files", "copied_from"}
    assert {k: v for k, v in copied.items() if k not in drop} == \
        {k: v for k, v in source.items() if k not in drop}
    assert copied["copied_from"] == {
        "library": str(lib.root.resolve()), "name": "pendulum/lts", "version": 1,
        "created": source["created"],
        "files": {f: e["sha256"] for f, e in source["files"].items()}}
    assert target.aliases("pendulum/lts") == {"latest": 2, "promoted": 1}
    assert target.verify("pendulum/lts", 1)["ok"]
    obs = np.zeros((3, lib.load("pendulum/lts").obs_dim), np.float32)
    z = lib.load("pendulum/lts").latent(1)
    np.testing.assert_array_equal(target.load("pendulum/lts", 1).act(obs, z),
                                  lib.load("pendulum/lts", 1).act(obs, z))


def test_copy_from_refuses_and_writes_nothing(library, tmp_path):
    lib, _ = library
    target = SkillLibrary(tmp_path / "main")
    with pytest.raises(SkillLibraryError, match="same library"):
        lib.copy_from(SkillLibrary(lib.root), "pendulum/lts")
    with pytest.raises(VersionNotFoundError):
        target.copy_from(lib, "pendulum/lts@9")
    with pytest.raises(ReadOnlyLibraryError):
        pretrained().copy_from(lib, "pendulum/lts")
    path = _version_dir(lib, "pendulum/lts", 2) / "policy.onnx"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(IntegrityError, match="pendulum/lts@2"):
        target.copy_from(lib, "pendulum/lts@2")
    assert not target.root.exists() and lib.versions("pendulum/lts") == [1, 2]
    shipped = pretrained()
    master = next(n for n in shipped.names() if n.endswith("-master"))
    with pytest.raises(ManifestError, match="only skills versions"):
        target.copy_from(shipped, master)
    assert not target.root.exists()


PUBLISH = """
import sys
from skilllib import SkillLibrary
lib = SkillLibrary(sys.argv[1], lock_timeout=60)
print(lib.publish(sys.argv[2], "race/skills"), flush=True)
"""


def test_concurrent_publishers_get_distinct_gap_free_versions(tmp_path, trained):
    _, exported = trained("pendulum")
    root = tmp_path / "lib"
    procs = [subprocess.Popen([sys.executable, "-c", PUBLISH, str(root), exported],
                              stdout=subprocess.PIPE, text=True) for _ in range(8)]
    versions = sorted(int(p.communicate(timeout=120)[0]) for p in procs)
    assert all(p.returncode == 0 for p in procs)
    assert versions == list(range(1, 9))
    lib = SkillLibrary(root)
    assert lib.versions("race/skills") == versions
    assert all(lib.verify("race/skills", v)["ok"] for v in versions)


LOOP = """
import sys, time
import onnx, onnxruntime  # imported before "ready": a kill should land in publish, not imports
from skilllib import SkillLibrary
lib = SkillLibrary(sys.argv[1])
# a first publish (to another name) pays the first-call costs (ONNX checks, sessions) before
# "ready", so every publish after it lasts what the calibration measured and a kill drawn in
# that span can land inside one
lib.publish(sys.argv[2], "warm/skills")
print("ready", flush=True)
while True:
    start = time.perf_counter()
    lib.publish(sys.argv[2], "crash/skills")
    print("done", time.perf_counter() - start, flush=True)
"""


def _publisher(root, exported):
    proc = subprocess.Popen([sys.executable, "-c", LOOP, str(root), exported],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.slow
def test_sigkill_mid_publish_leaves_no_partial_version(tmp_path, trained):
    _, exported = trained("pendulum")
    root = tmp_path / "lib"
    lib = SkillLibrary(root)
    # calibrate: how long does one publish take on this machine right now?
    proc = _publisher(root, exported)
    durations = [float(proc.stdout.readline().split()[1]) for _ in range(3)]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    span = 2 * float(np.median(durations))
    rng = np.random.default_rng(0)
    interrupted, kills = 0, 0
    # 10 kills, and more (up to 60) until one lands while a publish is staging: on a loaded
    # machine the staging part of a publish can be missed by 10 random kills
    while kills < 10 or (interrupted == 0 and kills < 60):
        kills += 1
        proc = _publisher(root, exported)
        time.sleep(float(rng.uniform(0.0, span)))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        interrupted += (root / ".staging").exists()
        folder = root / "crash" / "skills"
        numbers = sorted(int(d.name) for d in folder.iterdir() if d.name.isdigit())
        assert numbers == lib.versions("crash/skills")  # every visible folder is complete
        for v in numbers:
            assert lib.verify("crash/skills", v)["ok"]
    assert len(lib.versions("crash/skills")) >= 3
    assert interrupted > 0, f"no kill of {kills} landed inside a publish; it proved nothing"
    # the next publish takes the number after every version ever published (complete or
    # recorded in .last_version), and the interrupted ones left nothing behind
    before = lib.versions("crash/skills")
    recorded = int((folder / ".last_version").read_text())
    published = lib.publish(exported, "crash/skills")
    assert published == max(recorded, *before) + 1
    assert lib.versions("crash/skills") == [*before, published]
    assert not (root / ".staging").exists()


@pytest.mark.parametrize("name, code", [
    ("InvalidNameError", 2), ("VersionNotFoundError", 2), ("InvalidInputError", 2),
    ("LibraryNotFoundError", 2), ("MissingDependencyError", 2), ("EnvSpecError", 2),
    ("IntegrityError", 1), ("ManifestError", 1), ("ModelFormatError", 1),
    ("LockTimeoutError", 1), ("ReadOnlyLibraryError", 1), ("SkillLibraryError", 1)])
def test_every_error_maps_to_its_exit_code_on_one_line(name, code, capsys):
    """Bad input exits 2, a library failing its checks 1, each as one line naming it; every
    error skilllib exports is a SkillLibraryError, so one ``except`` catches them all."""
    import skilllib
    import skilllib.errors
    from skilllib.cli.usage import report_errors

    assert sorted(skilllib.errors.__all__) == sorted(
        ["EnvSpecError", "IntegrityError", "InvalidInputError", "InvalidNameError",
         "LibraryNotFoundError", "LockTimeoutError", "ManifestError", "MissingDependencyError",
         "ModelFormatError", "ReadOnlyLibraryError", "SkillLibraryError",
         "VersionNotFoundError"])
    cls = getattr(skilllib, name)

    def fail() -> int:
        raise cls(f"the {name} message")

    with pytest.raises(SkillLibraryError):
        fail()
    assert report_errors(fail) == code
    assert capsys.readouterr().err == f"skilllib: error: the {name} message\n"


def test_a_bug_is_not_reported_as_bad_input():
    """A plain ValueError (or any other exception) is a bug, not user input: it propagates
    with its traceback (exit 1), never one line and exit 2."""
    from skilllib.cli.usage import report_errors

    def bug() -> int:
        raise ValueError("an internal invariant broke")

    with pytest.raises(ValueError, match="internal invariant"):
        report_errors(bug)


def test_shipped_library_verifies_and_masters_match_their_skills():
    from meta import load_master
    from skilllib.envs import ENVS

    lib = pretrained()
    names = lib.names()
    envs = sorted({name.split("/")[0] for name in names})
    assert set(ENVS) <= set(envs)  # every preset, and envs beyond them
    for name in names:
        for version in lib.versions(name):
            assert lib.verify(name, version)["ok"]
    for env in envs:
        for alg in ("lts", "diayn"):
            skills = lib.load(f"{env}/{alg}", "stable")
            assert skills.manifest["env"]["key"] == env
            assert skills.manifest["training"]["seed"] == 0
            master = load_master(lib, f"{env}/{alg}-master", "stable", skills)
            assert master.mode == ("path" if alg == "lts" else "weights")
    assert lib.load("pendulum/lts").manifest["metrics"]["heldout_primitive_accuracy"] >= 0.95
