"""The README's Python example runs and prints what the README says it prints.

What it prints is a recorded measurement: the output of one seeded run of the filter (R = 300,
seed 0), copied into the README, so comparing the two only says that the run did not change.
:func:`test_what_the_readme_example_prints_is_right` checks what the numbers mean as well,
against values derived here independently of the package.
"""

import ast
import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest
from reference import partition_log_evidence

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example() -> tuple[str, str]:
    """The example's code and the output the README shows for it."""
    text = README.read_text()
    section = text[text.index("## Ten lines of Python") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    shown = re.search(r"prints\n\n```\n(.*?)```", section, re.S).group(1)
    return code, shown


def test_readme_example_prints_what_the_readme_shows():
    code, shown = readme_example()
    assert len(code.strip().splitlines()) <= 12
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    assert out.getvalue() == shown  # the recorded run, reproduced exactly


def test_what_the_readme_example_prints_is_right():
    """The recorded numbers, checked by what they are (README defaults: Experiment I's
    hyperparameters, L = K = 10, one word per observation):

    - the concepts pair the observations by word (kitchen at even n, bedroom at odd n);
    - each printed mean is the NIW posterior mean (κ0 m0 + Σ x) / (κ0 + t) of that word's three
      points, computed here from the example's positions (m0 = 0, κ0 = 0.001);
    - the printed log evidence, a seeded SMC estimate, is within 0.15 of the exact log p(X),
      −27.79, enumerated over partitions by tests/reference.py (over 12 seeds the estimate at
      R = 300 has a standard deviation of 0.026: 0.15 is more than five of them).
    """
    _, shown = readme_example()
    concepts_line, means_line = shown.strip().splitlines()
    concepts = ast.literal_eval(concepts_line.split("concepts:")[1].split("log evidence")[0])
    printed_log_z = float(concepts_line.split("log evidence:")[1])
    means = np.array(ast.literal_eval(means_line.split(":", 1)[1]))
    assert len(concepts) == 6 and len(set(concepts)) == 2
    assert concepts[0::2] == [concepts[0]] * 3 and concepts[1::2] == [concepts[1]] * 3
    positions = np.array(
        [[(4.0 if n % 2 else 0.0) + 0.1 * n, (4.0 if n % 2 else 0.0) - 0.05 * n] for n in range(6)]
    )
    kappa0 = 0.001
    expected = {word: positions[word::2].sum(0) / (kappa0 + 3) for word in (0, 1)}
    assert len(means) == 2
    for mean in means:  # the order of the slots is the filter's; match each to its word
        word = int(np.linalg.norm(mean - expected[1]) < np.linalg.norm(mean - expected[0]))
        np.testing.assert_allclose(mean, expected[word], rtol=1e-12)
    exact = partition_log_evidence(
        positions,
        [n % 2 for n in range(6)],
        L=10,
        K=10,
        alpha=1.0,
        gamma=0.1,
        beta=0.01,
        m0=[0.0, 0.0],
        kappa0=kappa0,
        V0=[[1.5, 0.0], [0.0, 1.5]],
        nu0=4.0,
    )
    assert exact == pytest.approx(-27.79, abs=0.005)
    assert printed_log_z == pytest.approx(exact, abs=0.15)


def test_readme_opens_with_the_two_commands():
    lines = README.read_text().splitlines()
    block = lines[lines.index("```bash") + 1 : lines.index("```bash") + 3]
    assert "pip install" in block[0] and "spcoae explore" in block[0]
    assert block[1].endswith("-m pytest")
    assert "-m pytest" in (README.parent / ".ci" / "run").read_text()
