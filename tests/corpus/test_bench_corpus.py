"""``geomanip bench corpus`` end to end on a tiny selection (real planner, real episodes)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from geomanip.bench.answer_server import AnswerServer
from geomanip.bench.corpus_runner import CorpusEntry, load_corpus, run_corpus_benchmark
from geomanip.cli import main


@pytest.fixture(autouse=True)
def _egl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    monkeypatch.setenv("PYOPENGL_PLATFORM", os.environ.get("PYOPENGL_PLATFORM", "egl"))


def test_two_entries_one_seed_end_to_end(tmp_path: Path) -> None:
    """Two entries × seed 0 run through the command: both answers are planned and run, the
    built-in programs run as the baseline, results and table are written, and a re-run with
    the same --out skips every episode."""
    out = tmp_path / "corpus.json"
    argv = ["bench", "corpus", "--entries", "basketball-01/paper", "button-press-01/headings",
            "--seeds", "0", "--workers", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    rows = doc["rows"]
    assert sorted((r["kind"], r["task"]) for r in rows) == [
        ("corpus", "basketball"), ("corpus", "button-press"),
        ("library", "basketball"), ("library", "button-press")]
    assert all(r["planned"] and r["error"] is None for r in rows)
    s = doc["summary"]
    assert s["overall"]["episodes"] == 2 and s["overall"]["library"]["episodes"] == 2
    assert s["overall"]["parse_rate"] == 1.0
    assert s["overall"]["success_rate"] == sum(r["success"] for r in rows if r["kind"] == "corpus") / 2
    assert "| dev |" in out.with_suffix(".md").read_text()
    assert not out.with_suffix(".jsonl").exists()
    again = run_corpus_benchmark([e for e in load_corpus(["dev"]) if e.id in argv], out,
                                 seeds=[0], workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, 4)


def test_an_answer_without_a_program_is_a_refusal_not_an_episode(tmp_path: Path) -> None:
    """An answer the planner cannot accept is recorded as refused (planned False) with the
    static check's cause, and counts as a failed episode."""
    e = CorpusEntry(id="hammer-x/prose", split="dev", task="hammer", base="hammer-x",
                    layout="prose", task_text="hammer the nail into the block with the hammer",
                    answer="I am sorry, I cannot see a hammer in this picture.",
                    expected='- "hammer the nail into the block with the hammer":\n'
                             '  - "close" stage: (stage 1)\n    - <"grasp", "">\n')
    res = run_corpus_benchmark([e], tmp_path / "c.json", seeds=[0], workers=1, progress=False)
    row = next(r for r in res.rows if r["kind"] == "corpus")
    assert row["planned"] is False and row["success"] is False
    assert res.summary["overall"]["parse_rate"] == 0.0
    (cause,) = res.summary["episode_failure_causes"]
    assert cause.startswith("refused by the planner: parse")


def test_answer_server_serves_each_model_its_answer_and_404s_others() -> None:
    """The real openai client gets the answer of the model it names; an unknown model is a
    404 from the server."""
    import openai

    with AnswerServer({"corpus:a": "first", "corpus:b": "second"}) as server:
        client = openai.OpenAI(base_url=server.base_url, api_key="x", max_retries=0)
        for model, text in (("corpus:a", "first"), ("corpus:b", "second"), ("corpus:a", "first")):
            got = client.chat.completions.create(model=model, messages=[{"role": "user", "content": "?"}])
            assert got.choices[0].message.content == text
        with pytest.raises(openai.NotFoundError):
            client.chat.completions.create(model="corpus:zzz", messages=[{"role": "user", "content": "?"}])
        assert server.requests == {"corpus:a": 2, "corpus:b": 1, "corpus:zzz": 1}


def _fake_episode(ep) -> dict:  # type: ignore[no-untyped-def]
    return {"success": True, "planned": True, "steps": 1}


def test_a_resumed_run_reuses_only_rows_measured_on_the_same_code(tmp_path: Path) -> None:
    """Rows carry the code's commit; a re-run on the same commit skips them, a result file
    measured on other code (another commit, or none recorded) is measured afresh."""
    from geomanip.bench.corpus_runner import code_commit

    entries = [e for e in load_corpus(["dev"]) if e.id == "basketball-01/paper"]
    out = tmp_path / "c.json"
    first = run_corpus_benchmark(entries, out, seeds=[0], workers=1, progress=False,
                                 episode_fn=_fake_episode)
    assert first.ran == 2 and all(r["commit"] == code_commit() for r in first.rows)
    assert first.summary["protocol"]["commit"] == code_commit()
    same = run_corpus_benchmark(entries, out, seeds=[0], workers=1, progress=False,
                                episode_fn=_fake_episode)
    assert (same.ran, same.skipped) == (0, 2)
    doc = json.loads(out.read_text())
    for r in doc["rows"]:
        r["commit"] = "0000000 (other code)"
    out.write_text(json.dumps(doc))
    other = run_corpus_benchmark(entries, out, seeds=[0], workers=1, progress=False,
                                 episode_fn=_fake_episode)
    assert (other.ran, other.skipped) == (2, 0)
