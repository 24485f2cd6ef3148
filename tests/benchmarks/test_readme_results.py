"""The README's table of the paper's artefacts is generated from the result files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import readme_results  # noqa: E402

FINAL = ("arm,label,runs,mean,mean_low,mean_high,iqm,iqm_low,iqm_high,paper,frames,episodes,"
         "minutes\n")  # fmt: skip


def _folder(root: Path, name: str, seeds: list[int], done: list[int], calls=(1,)) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    manifest = {"experiment": name.split("_")[0], "artefact": "fig3b_maze", "recipe": "fast",
                "seeds": seeds}  # fmt: skip
    (folder / "manifest.json").write_text(json.dumps(manifest))
    for seed, c in zip(done, calls):
        run = {"arm": "joint", "seed": seed, "frames": 2e7 + seed, "episodes": 8e5, "calls": c}
        (folder / f"joint_seed{seed}.json").write_text(json.dumps(run))
    return folder


def test_the_committed_readme_block_is_what_the_committed_results_give():
    assert readme_results.main(["--check"]) == 0


def test_each_arm_is_a_row_with_its_seeds_interval_budget_and_figure(tmp_path):
    results, figures = tmp_path / "results", tmp_path / "figures"
    folder = _folder(results, "fig3b_fast", [0, 1, 2], [0, 1], calls=(1, 2))
    (folder / "final.csv").write_text(
        FINAL + "joint,joint,2,0.5,0.41,0.59,0.5,0.4,0.6,,2e7,8e5,3\n"
    )
    _folder(results, "fig4a_fast", [0, 1, 2], [0])  # no final.csv yet: no row
    figures.mkdir()
    (figures / "fig3b_maze_fast.png").write_bytes(b"png")
    (rows,) = readme_results.lines(results, figures, base=tmp_path)
    assert rows == ("| fig3b_maze | fast | joint | 2 of 3 (0, 1) | 0.500 [0.410, 0.590] | — | "
                    "20.0M | 0.8M | 1-2 | [png](figures/fig3b_maze_fast.png) |")  # fmt: skip
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- experiments -->\nold\n<!-- /experiments -->\nend\n")
    args = ["--results", str(results), "--figures", str(figures), "--readme", str(readme)]
    assert readme_results.main([*args, "--check"]) == 1  # stale: nothing written
    assert "old" in readme.read_text()
    assert readme_results.main(args) == 0
    text = readme.read_text()
    assert text.startswith("intro\n<!-- experiments -->\n| artefact |") and rows in text
    assert text.endswith("<!-- /experiments -->\nend\n")
    assert readme_results.main([*args, "--check"]) == 0


def test_a_readme_without_the_block_is_named(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("no block here\n")
    with pytest.raises(SystemExit, match=r"has no <!-- experiments --> \.\.\. <!-- /experiments"):
        readme_results.main(["--results", str(tmp_path), "--readme", str(readme)])


def test_a_table1_block_holds_the_aggregated_table_of_its_recipe(tmp_path):
    results, figures = tmp_path / "results", tmp_path / "figures"
    results.mkdir()
    figures.mkdir()
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- experiments -->\n<!-- /experiments -->\n<!-- table1:faithful -->\n"
                      "old\n<!-- /table1:faithful -->\nb\n")  # fmt: skip
    args = ["--results", str(results), "--figures", str(figures), "--readme", str(readme)]
    assert readme_results.main(args) == 0
    assert "<!-- table1:faithful -->\nNo run has finished yet.\n<!-- /table1" in readme.read_text()
    (figures / "table1_faithful.md").write_text("| agent | multitask |\n| modular | 0.90 |\n")
    assert readme_results.main([*args, "--check"]) == 1
    assert readme_results.main(args) == 0
    assert (
        "faithful -->\n| agent | multitask |\n| modular | 0.90 |\n<!-- /table1:faithful -->\nb\n"
        in (readme.read_text())
    )
    assert readme_results.main([*args, "--check"]) == 0
