"""inspect/novelty.py: `chungus-bullet inspect novelty` replays the trigger over novelty.npz files."""
import numpy as np
import pytest

from chungus_bullet.cli import main
from chungus_bullet.errors import UserError
from chungus_bullet.inspect.novelty import find_records, variants
from chungus_bullet.perception.novelty import replay


def write_record(path, seed=0, n=40, tamper=False):
    """A synthetic record as NoveltyRecord writes it: the novel asks are the trigger's own, frame 7
    a reroute ask."""
    rng = np.random.default_rng(seed)
    tok = (rng.normal(size=(n, 16)) * np.repeat(rng.uniform(0.2, 2.0, size=(n // 8, 1)), 8, axis=0)).astype(np.float32)
    asked_i = replay(tok, 1.0, forced=[7], second_gap=2)
    asked = np.zeros(n, bool)
    asked[asked_i] = True
    if tamper:
        asked[[i for i in range(n) if not asked[i]][0]] = True
    reason = np.array(["" if not a else ("reroute" if i == 7 else "novel") for i, a in enumerate(asked)])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, token=tok, alpha=np.float64(1.0), asked=asked, reason=reason, second_gap=np.int64(2),
             tick=np.arange(n) * 5, prior=np.zeros((0, 16), np.float32))
    return path


def test_a_record_replays_to_its_own_asks_and_prints_the_variants(tmp_path, capsys):
    write_record(tmp_path / "ep" / "novelty.npz")
    assert main(["inspect", "novelty", str(tmp_path / "ep")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("| episode | frames | asked (novel) | replay = episode | alpha 1.5 | alpha 2 | cosine")
    assert "2nd at frame 3" in out[0] and "every 2nd frame" in out[0]
    assert "| 40 |" in out[2] and "| yes |" in out[2]
    assert len(out) == 3                                # one episode: no medians


def test_a_campaign_folder_gets_medians_and_a_mismatch_exits_1(tmp_path, capsys):
    for s in range(3):
        write_record(tmp_path / "camp" / "episodes" / "lot-lot" / "chungus" / f"seed{s}" / "novelty.npz", seed=s)
    write_record(tmp_path / "camp" / "episodes" / "lot-lot" / "other" / "seed0" / "novelty.npz", tamper=True)
    assert main(["inspect", "novelty", str(tmp_path / "camp")]) == 1
    cap = capsys.readouterr()
    assert cap.out.count("| yes |") == 3 and cap.out.count("| **no** |") == 1
    assert "| median over | episodes | asked |" in cap.out and "chungus | 3 |" in cap.out
    assert cap.err.strip() == "warning: 1 episode(s) replayed to other asks than they made"


def test_variants_of_the_trigger_count_on_the_same_frames(tmp_path):
    with np.load(write_record(tmp_path / "novelty.npz")) as z:
        rec = {k: z[k] for k in z.files}
    asks, counts = variants(rec)
    assert asks == list(np.flatnonzero(rec["asked"]))
    assert counts["alpha 2"] <= counts["alpha 1.5"] <= len(asks)        # a higher threshold asks less
    assert all(c >= 1 for c in counts.values())                       # the reroute ask stays


@pytest.mark.parametrize("what, message", [
    ("missing", "missing: no such file or folder"),
    ("empty", "no novelty.npz under"),
    ("text", "not a novelty record (not an .npz file)"),
    ("keys", "not a novelty record (KeyError"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, what, message):
    (tmp_path / "empty").mkdir()
    (tmp_path / "text").write_text("hello\n")
    np.savez(tmp_path / "keys.npz", token=np.zeros((3, 4), np.float32))
    arg = {"missing": "missing", "empty": "empty", "text": "text", "keys": "keys.npz"}[what]
    assert main(["inspect", "novelty", str(tmp_path / arg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    with pytest.raises(UserError):
        find_records([tmp_path / "missing"])
