"""The committed label form (gpnet_ros.data.labels): made from a recipe with one call, the same
bytes when made again, verified against its manifest, objects rebuilt from their recipe and
checked, and clear errors for a corrupt file, another version or an object that differs."""
from __future__ import annotations

import json
import logging
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_runs import gpnet, run

from gpnet_ros.data.generate import GenerateConfig
from gpnet_ros.data.label_recipe import LabelRecipe, make_label_set, read_recipe
from gpnet_ros.data.labels import (
    LabelError,
    ShardRecipe,
    load_shard,
    read_label_manifest,
    rebuild_objects,
    verify_labels,
)

RECIPE = LabelRecipe(GenerateConfig(grasps_per_object=30, views=0, seed=3),
                     (ShardRecipe("tiny", seed=0, per_category=1),))


@pytest.fixture(scope="module")
def label_set(tmp_path_factory):
    """Two categories' worth would do; per_category=1 over the 8 categories is 8 small objects."""
    work, out = tmp_path_factory.mktemp("work"), tmp_path_factory.mktemp("labels")
    manifest = make_label_set(RECIPE, work, out, workers=1)
    return work, out, manifest


@pytest.mark.slow
def test_the_label_set_holds_every_object_and_reads_back(label_set):
    work, out, manifest = label_set
    entry = manifest["shards"][0]
    assert manifest["counts"]["objects"] == len(entry["objects"]) == 8
    arrays = load_shard(out, "tiny")
    assert list(arrays["names"]) == sorted(arrays["names"]) and arrays["offsets"][-1] == manifest["counts"]["grasps"]
    for k, o in enumerate(entry["objects"]):
        a, b = arrays["offsets"][k], arrays["offsets"][k + 1]
        assert b - a == o["grasps"] and int((arrays["grasp_labels"][a:b] == 0).sum()) == o["positives"]
        definition = json.loads(str(arrays["definitions"][k]))
        assert "/" not in definition["mesh_path"] and "collision_paths" not in definition   # nothing machine-bound
    assert verify_labels(out) == []
    assert not any(p.suffix == ".obj" for p in out.rglob("*"))   # objects are rebuilt, not stored


@pytest.mark.slow
def test_made_again_it_has_the_same_checksums(label_set, tmp_path):
    """From scratch (objects, labels, pack): the same shard file, byte for byte."""
    _, out, manifest = label_set
    again = make_label_set(RECIPE, tmp_path / "work", tmp_path / "labels", workers=1)
    assert again["shards"][0]["sha256"] == manifest["shards"][0]["sha256"]
    assert (tmp_path / "labels" / "tiny.npz").read_bytes() == (out / "tiny.npz").read_bytes()
    assert again["manifest_id"] == manifest["manifest_id"]


@pytest.mark.slow
def test_objects_are_rebuilt_from_the_recipe_and_checked(label_set, tmp_path, caplog):
    _, out, manifest = label_set
    objects = rebuild_objects(out, "tiny", tmp_path / "objects")
    assert len(list(objects.glob("*.json"))) == 8
    name = manifest["shards"][0]["objects"][0]["name"]
    mesh = objects / json.loads((objects / f"{name}.json").read_text())["mesh_path"]
    text = mesh.read_text()
    # another CPU's floating point: one coordinate differs in its ninth decimal
    line = next(ln for ln in text.splitlines() if ln.startswith("v "))
    x = line.split()
    nudged = f"v {float(x[1]) + 1e-9:.9f} {x[2]} {x[3]}"
    mesh.write_text(text.replace(line, nudged, 1))
    with caplog.at_level(logging.WARNING, logger="gpnet_ros.data.labels"):
        rebuild_objects(out, "tiny", objects)
    assert "1 object(s) rebuilt with files that differ" in caplog.text and name in caplog.text
    # another library would have made another mesh: another vertex, or one moved by 0.1 mm
    for changed in (text + "v 0 0 0\n", text.replace(line, f"v {float(x[1]) + 1e-4:.9f} {x[2]} {x[3]}", 1)):
        mesh.write_text(changed)
        with pytest.raises(LabelError, match=f"object {name} of shard 'tiny' rebuilt differently"):
            rebuild_objects(out, "tiny", objects)


@pytest.mark.slow
def test_verify_names_a_corrupt_label_file(label_set, tmp_path):
    _, out, _ = label_set
    copy = tmp_path / "labels"
    shutil.copytree(out, copy)
    data = bytearray((copy / "tiny.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / "tiny.npz").write_bytes(bytes(data))
    res = run(gpnet("data", "verify", copy))
    assert res.returncode == 1 and "tiny.npz is corrupt" in res.stdout, res.stdout + res.stderr
    (copy / "tiny.npz").unlink()
    assert "tiny.npz is missing" in verify_labels(copy)[0]
    assert run(gpnet("data", "verify", out)).returncode == 0


@pytest.mark.slow
def test_a_manifest_of_another_version_or_corrupt_is_refused(label_set, tmp_path):
    _, out, _ = label_set
    copy = tmp_path / "labels"
    shutil.copytree(out, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    (copy / "manifest.json").write_text(json.dumps({**manifest, "version": 99}))
    with pytest.raises(LabelError, match="label version 99"):
        read_label_manifest(copy)
    (copy / "manifest.json").write_text("{not json")
    with pytest.raises(LabelError, match="manifest.json is corrupt"):
        verify_labels(copy)


def test_the_recipe_file_is_checked(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("generator: {grasps_per_object: 30, views: 0}\nshards:\n  - {name: a, per_category: 1}\n")
    assert read_recipe(good).shards == (ShardRecipe("a", per_category=1),)
    bad = tmp_path / "bad.yaml"
    bad.write_text("generator: {grasps: 30}\nshards:\n  - {name: a}\n")
    with pytest.raises(ValueError, match="unknown generator keys"):
        read_recipe(bad)


def test_the_committed_v2_recipe_parses():
    recipe = read_recipe(Path(__file__).resolve().parents[1] / "config" / "labels_v2.yaml")
    assert [s.name for s in recipe.shards] == ["random_urdfs", "families", "categories"]
    assert recipe.generator.views == 0 and np.isclose(recipe.generator.val_fraction, 0.05)


def test_the_v3_categories_recipe_is_v2s_categories_shard_with_shape_version_3():
    config = Path(__file__).resolve().parents[1] / "config"
    v2, v3 = read_recipe(config / "labels_v2.yaml"), read_recipe(config / "labels_v3_categories.yaml")
    assert v3.generator == v2.generator
    assert v3.shards == (replace(v2.shards[2], shape_version=3),)
    # a manifest stores shape_version only where it is not 2: the v2 recipes read back unchanged
    assert "shape_version" not in v2.shards[2].to_dict() and v3.shards[0].to_dict()["shape_version"] == 3
    assert ShardRecipe(**v3.shards[0].to_dict()) == v3.shards[0]


def test_the_v4_categories_recipe_is_v3s_with_the_bowls_opened_to_the_stroke():
    from gpnet_ros.gripper.spec import STROKE

    config = Path(__file__).resolve().parents[1] / "config"
    v3, v4 = read_recipe(config / "labels_v3_categories.yaml"), read_recipe(config / "labels_v4_categories.yaml")
    assert v4.shards == v3.shards
    assert v4.generator == replace(v3.generator, open_width_by_category={"bowl": STROKE})


def test_a_label_set_can_lend_some_of_its_shards():
    """``labels/<set>:<shard>,...`` reads as the set with those shards only (in the set's order),
    under an id that names them, with their counts; files resolve in the set's folder; an
    unknown or missing shard name is refused."""
    from gpnet_ros.data.labels import LabelError, is_label_set, label_set_folder, load_shard, read_label_manifest

    root = Path(__file__).resolve().parents[1] / "labels" / "gpnet_v2"
    whole = read_label_manifest(root)
    part = read_label_manifest(f"{root}:families,random_urdfs")
    assert [s["recipe"]["name"] for s in part["shards"]] == ["random_urdfs", "families"]
    assert part["manifest_id"] == f"{whole['manifest_id']}:random_urdfs,families"
    categories = [s for s in whole["shards"] if s["recipe"]["name"] == "categories"][0]
    assert part["counts"]["objects"] == whole["counts"]["objects"] - len(categories["objects"])
    assert is_label_set(f"{root}:families") and label_set_folder(f"{root}:families") == root
    spec = f"{root}:families"
    assert len(load_shard(spec, "families", read_label_manifest(spec))["names"]) == 1200
    with pytest.raises(LabelError, match="no shard 'categories'"):
        load_shard(spec, "categories", read_label_manifest(spec))
    with pytest.raises(LabelError, match="no shard"):
        read_label_manifest(f"{root}:nosuch")
    with pytest.raises(LabelError, match="no shard names"):
        read_label_manifest(f"{root}:")
