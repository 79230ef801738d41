"""Using what was learned, after a full ``ig-cost`` run on the built-in home (``default``,
79 candidates, R = 300, seed 0, the README's run): ``where`` finds the places, ``what`` names
them, the exported concept map follows its schema and answers as the particles do,
``show-run`` replays the run, and bad input is one clear line with exit 2.

The run is made once (a session fixture, about a minute on two loaded cores).
"""

from __future__ import annotations

import csv
import json
import re
import shutil
from collections import Counter
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import torch
import yaml

from spcoae_torch.cli import main
from spcoae_torch.concepts import ConceptMap
from spcoae_torch.envs import load_environment
from spcoae_torch.envs.travel import main_component
from spcoae_torch.errors import UserError
from spcoae_torch.exploration.learned import heaviest_particle
from spcoae_torch.exploration.replay import replay_run
from spcoae_torch.exploration.session import explore, restore_explorer

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "docs" / "concept_map.schema.json").read_text())
README = ROOT / "README.md"
PARTICLES = 300


@pytest.fixture(scope="session")
def run(tmp_path_factory) -> Path:
    """A full ``ig-cost`` run on ``default`` (every candidate once), R = 300."""
    out = tmp_path_factory.mktemp("concepts") / "default-ig-cost-seed0"
    explore(out, {"particles": PARTICLES}, progress=False)
    return out


@pytest.fixture(scope="session")
def env():
    return load_environment("default")


def nearest_place(env, point: np.ndarray) -> str:
    """The ground-truth place of the candidate nearest to ``point``."""
    a = int(np.argmin(np.linalg.norm(env.candidates - point, axis=1)))
    return env.place_names[env.place_of[a]]


def test_where_finds_the_places_and_what_names_them(run, env):
    """``where kitchen`` goes to the kitchen; ``where`` finds at least 7 of the 10 places
    (its goal's nearest candidate lies in the place); ``what`` at the goal names the place
    first for at least 7, and wherever ``where`` found a place that ``what`` does not name,
    ``where`` used a concept of two places.

    Measured at R = 300, seed 0: ``where`` 7 of 10, ``what`` 7 of 10. The entrance's concept
    shares its position distribution with the corridor's and bedroom_A's with the bathroom's,
    and bedroom_B and the toilet share one concept (0.56, 0.42): ``where`` takes entrance to
    the corridor, bedroom_A to the bathroom and toilet to bedroom_B. (Before issue 17's rewrite
    of the update, the tie rule of ``select`` and the IG's merged particles, the same settings
    took other paths and found 8, then 7 of 10: the count moves with the trajectory.)
    """
    cmap = ConceptMap.load(run / "concepts.yaml")
    grid = cmap.occupancy()
    reachable = main_component(grid)
    found, named, merged = [], [], []
    for place in env.place_names:
        answer = cmap.where([place])
        rows, cols = grid.world_to_cell(answer.goal)
        assert reachable[rows, cols], f"the goal of {place} is not a free, reachable cell"
        if nearest_place(env, answer.goal) == place:
            found.append(place)
        if cmap.what(answer.goal).words[0]["word"] == place:
            named.append(place)
        if len(answer.concept["words"]) > 1:  # two names of positive PMI: merged places
            merged.append(place)
    assert "kitchen" in found
    assert len(found) >= 7, found
    assert len(named) >= 7, named
    assert set(found) - set(named) <= set(merged), (found, named, merged)


def test_the_run_writes_its_concept_map_and_it_follows_the_schema(run, tmp_path):
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    written = yaml.safe_load((run / "concepts.yaml").read_text())
    jsonschema.validate(written, SCHEMA)
    assert written == ConceptMap.from_run(run).to_dict()  # the end of the run = its checkpoint
    argv = ["export", str(run), "--particle", "weighted", "--out", str(tmp_path / "w.json")]
    assert main(argv) == 0
    weighted = json.loads((tmp_path / "w.json").read_text())
    jsonschema.validate(weighted, SCHEMA)
    assert weighted["source"]["particle"] == "weighted"
    assert ConceptMap.load(tmp_path / "w.json").to_dict() == weighted


def _gaussians(mu: torch.Tensor, sigma: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """N(x_n | μ_rk, Σ_rk): ``mu [R, K, 2]``, ``sigma [R, K, 2, 2]``, ``x [N, 2]`` ->
    ``[N, R, K]``."""
    normal = torch.distributions.MultivariateNormal(mu, covariance_matrix=sigma)
    return normal.log_prob(x[:, None, None, :]).exp()


def test_the_files_answers_are_the_particles(run, env):
    """p(x | S) and p(S | x) of the files, best and weighted, against the particles' own
    posterior means over every one of their L concepts and K position distributions (no
    merging): the heaviest particle, and the mixture over all R particles,
    p(x | S) = Σ_r w_r p_r(x, S) / Σ_r w_r p_r(S)."""
    explorer = restore_explorer(run)
    pf = explorer.filter
    theta = pf.posterior_means()
    pi, phi, W = theta["pi"], theta["phi"], theta["words.W"]  # [R, L], [R, L, K], [R, L, G]
    mu, sigma = theta["position.mu"], theta["position.Sigma"]
    vocabulary = pf.model.component("words").words
    weights = pf.weights()
    rng = np.random.default_rng(1)
    points = np.concatenate([env.candidates, rng.uniform([-6, -4.5], [6, 4.5], (40, 2))])
    x = torch.as_tensor(points, dtype=torch.float64)
    gauss = _gaussians(mu, sigma, x)  # [N, R, K]
    best = heaviest_particle(pf)
    copies = [
        r
        for r in range(pf.num_particles)
        if all(torch.equal(t[r], t[best]) for t in theta.values())
    ]
    groups = Counter(
        tuple(torch.cat([t[r].flatten() for t in theta.values()]).tolist())
        for r in range(pf.num_particles)
    )
    assert len(copies) == max(groups.values())  # the best has the most copies
    for particle, w in (("best", None), ("weighted", weights)):
        cmap = ConceptMap.load(ConceptMap.from_run(run, particle).save(run / f"{particle}.yaml"))
        mass = torch.zeros(pf.num_particles, dtype=torch.float64)
        if w is None:
            mass[best] = 1.0
        else:
            mass = w
        for place in vocabulary:
            g = vocabulary.index(place)
            joint = mass[:, None] * pi * W[..., g]  # p(r, C = l, S = s) [R, L]
            p_x = torch.einsum("rl,rlk,nrk->n", joint, phi, gauss) / joint.sum()
            assert np.allclose(
                np.exp(cmap.log_density(points, [place])), p_x.numpy(), rtol=1e-9, atol=0
            )
        for n in range(0, len(points), 7):
            a = torch.einsum("r,rl,rlk,rk->rl", mass, pi, phi, gauss[n])  # p(r, C, x)
            p_s = torch.einsum("rl,rlg->g", a, W) / a.sum()
            marginal = torch.einsum("r,rl,rlg->g", mass, pi, W)
            answer = {w_["word"]: w_ for w_ in cmap.what(points[n]).words}
            for g, word in enumerate(vocabulary):
                assert np.isclose(answer[word]["probability"], float(p_s[g]), rtol=1e-9)
                assert np.isclose(
                    answer[word]["pmi"], float(torch.log(p_s[g] / marginal[g])), rtol=1e-9
                )


def test_where_goes_to_the_highest_point_of_p_x_given_s(run):
    """The goal is the mode: no cell centre of the map has a higher p(x | S)."""
    cmap = ConceptMap.load(run / "concepts.yaml")
    for place in ("kitchen", "corridor", "living_room"):
        answer = cmap.where([place])
        assert not answer.snapped
        peak = cmap.density_grid([place]).max()
        assert np.exp(cmap.log_density(answer.goal[None], [place]))[0] >= peak * (1 - 1e-12)


def test_show_run_replays_the_log_to_any_step(run):
    """Replaying every step gives the checkpoint's particles (checked inside); the ARIs
    recomputed at step N are the run's own at step N."""
    with (run / "steps.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    for n in (20, len(rows)):
        replayed = replay_run(run, n)
        assert replayed.explorer.state.steps == n
        log = [json.loads(line) for line in (run / "observations.jsonl").read_text().splitlines()]
        assert replayed.explorer.history == [r["candidate"] for r in log[:n]]
        scores = replayed.scores()
        for key in ("ari_C", "ari_i", "ari_C_padded", "ari_i_padded"):
            assert round(scores[key], 4) == float(rows[n - 1][key])
    final = restore_explorer(run)
    for name, tensor in final.filter.state.tensors().items():
        assert torch.equal(tensor, replayed.explorer.filter.state.tensors()[name]), name


def test_show_run_draws_the_step(run, tmp_path, capsys):
    out = tmp_path / "step20.png"
    assert main(["show-run", str(run), "--step", "20", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "step 20 of 79, ARI C" in printed and f"wrote {out}" in printed
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_log_of_another_run_is_refused(run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("tensorboard"))
    lines = (copy / "observations.jsonl").read_text().splitlines()
    record = json.loads(lines[4])
    record["observation"]["position"][0] += 0.01
    lines[4] = json.dumps(record)
    (copy / "observations.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match="do not belong together"):
        replay_run(copy, 10)


def test_the_commands_print_their_answers(run, capsys):
    assert main(["where", str(run), "kitchen", "--top", "3"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["concept"]["words"][0] == "kitchen" and len(answer["candidates"]) == 3
    x, y = answer["goal"]
    assert main(["what", str(run / "concepts.yaml"), str(x), str(y)]) == 0
    assert json.loads(capsys.readouterr().out)["words"][0]["word"] == "kitchen"
    assert main(["export", str(run), "--out", str(run / "again.yaml")]) == 0
    printed = capsys.readouterr().out
    assert "(the best particle)" in printed and "kitchen (0.99)" in printed
    assert yaml.safe_load((run / "again.yaml").read_text()) == yaml.safe_load(
        (run / "concepts.yaml").read_text()
    )


def test_where_draws_p_x_given_s(run, tmp_path, capsys):
    out = tmp_path / "kitchen.png"
    assert main(["where", str(run), "kitchen", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["words"] == ["kitchen"]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _no_checkpoint(run: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "no-checkpoint"
    folder.mkdir()
    for name in ("config.json", "observations.jsonl"):
        shutil.copy(run / name, folder / name)
    return folder


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["export", "{bare}"], "has no checkpoint.pt"),
        (["where", "{bare}", "kitchen"], "has no checkpoint.pt"),
        (["what", "{bare}", "0", "0"], "has no checkpoint.pt"),
        (["show-run", "{bare}"], "has no checkpoint.pt"),
        (["show-run", "{run}", "--step", "80"], "step 80 is past the end"),
        (["show-run", "{run}", "--step", "-1"], "step -1 is before the start"),
        (["where", "{run}", "kitchn"], "closest known words: kitchen"),
        (["where", "{run}/concepts.yaml", "sofa"], "the word 'sofa' was never heard"),
        (["what", "{run}", "100", "0"], "(100, 0) is off the map"),
        (["what", "{run}/concepts.yaml", "0", "-9"], "(0, -9) is off the map"),
        (["what", "{run}/concepts.yaml", "--", "-7", "0"], "(-7, 0) is off the map"),
        (["export", "{run}/nothing"], "no such run folder"),
        (["where", "{run}/nothing", "kitchen"], "no such run folder or concept-map file"),
        (["where", "{run}/concepts.yaml", "kitchen", "--particle", "best"], "concept-map file"),
    ],
)
def test_bad_input_is_one_clear_line(run, tmp_path, capsys, args, message):
    bare = _no_checkpoint(run, tmp_path)
    argv = [a.format(run=run, bare=bare) for a in args]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("spcoae: error: ") and message in err, err


def test_labels_and_tensorboard_of_the_run(run, monkeypatch):
    """Ellipse labels hold only words of positive PMI; TensorBoard has the last step's
    picture and PMI words, and the seed and the candidate count as hparams, not metrics."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    from spcoae_torch.exploration import monitor

    explorer = restore_explorer(run)
    view = monitor.learned_view(explorer)
    assert any(v < 0 for words in view.words.values() for _, v in words)  # there are some
    drawn = {}
    monkeypatch.setattr(monitor, "draw_learned", lambda *a, **kw: drawn.update(kw["labels"]))
    view.draw(None, explorer.env, top=5)
    positive = {w for words in view.words.values() for w, v in words if v > 0}
    assert drawn and {w for text in drawn.values() for w in text.split("\n")} <= positive

    events = EventAccumulator(str(run / "tensorboard"), size_guidance={"images": 0}).Reload()
    steps = [e.step for e in events.Images("map/learned")]
    assert steps[-1] == 79 and 75 in steps and 1 in steps
    assert [e.step for e in events.Tensors("words/pmi/text_summary")][-1] == 79
    hparams = EventAccumulator(str(run / "tensorboard" / "hparams")).Reload()
    content = hparams.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    start = plugin_data_pb2.HParamsPluginData.FromString(content).session_start_info
    assert start.hparams["seed"].number_value == 0
    assert start.hparams["candidates"].number_value == 79
    metrics = set(hparams.Tags()["scalars"])
    assert "final/ari_C_padded" in metrics
    assert not {"final/seed", "final/candidates"} & metrics


def test_steps_csv_is_rounded_to_what_the_values_mean(run):
    with (run / "steps.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        for key, places in (("x", 6), ("cumulative_m", 6), ("ari_C", 4), ("ari_i_padded", 4)):
            assert round(float(row[key]), places) == float(row[key]), (key, row[key])
    summary = json.loads((run / "summary.json").read_text())
    assert summary["ari_C_padded"] == float(rows[-1]["ari_C_padded"])


def readme_commands() -> list[tuple[list[str], str]]:
    """The commands of the README's "Using what was learned" and the output it shows."""
    text = README.read_text()
    section = text[text.index("## Using what was learned") :]
    section = section[: section.index("\n## ", 1)]
    return [
        (command.split(), shown)
        for command, shown in re.findall(r"```\n\$ spcoae (.*?)\n(.*?)```", section, re.S)
    ]


def test_the_readme_shows_what_the_commands_print(run, tmp_path, capsys):
    """The README's outputs are this fixture's run (the README's run: same settings, seed)."""
    commands = readme_commands()
    assert [argv[0] for argv, _ in commands] == ["export", "where", "what", "show-run"]
    for argv, shown in commands:
        argv = [str(run) if a == "runs/default-ig-cost-seed0" else a for a in argv]
        if "--out" in argv:
            i = argv.index("--out") + 1
            shown = shown.replace(f"wrote {argv[i]}", f"wrote {tmp_path / argv[i]}")
            argv[i] = str(tmp_path / argv[i])
        assert main(argv) == 0
        assert capsys.readouterr().out == shown.replace("runs/default-ig-cost-seed0", str(run))
