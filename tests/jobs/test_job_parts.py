"""The dataset job's parts: manifest parsing, shares, fingerprints, the prefetching loader."""

import os
import threading
import time

import pytest

from jaxrisk.jobs.digests import fingerprint, folder_hashes, intact, same_inputs
from jaxrisk.jobs.manifest import parse_manifest, read_manifest, share
from jaxrisk.jobs.prefetch import Prefetcher


def _manifest(tmp_path, text: str):
    path = tmp_path / "m.txt"
    path.write_text(text)
    return read_manifest(str(path))


def test_manifest_lines_names_and_keys(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "scene.npz").touch()
    (tmp_path / "b" / "scene.npz").touch()
    (tmp_path / "clip 7.mp4").touch()
    (tmp_path / "cup.csv").touch()
    entries = _manifest(
        tmp_path,
        "# dataset\n\n a/scene.npz\nb/scene.npz   # the same stem\n"
        "'clip 7.mp4' fps=30 intrinsics=30,31,16,12 held_trajectory=cup.csv\n"
        "a/scene.npz name=scene-2\n",
    )
    assert [e.name for e in entries] == ["scene", "scene-3", "clip_7", "scene-2"]
    assert entries[0].path == str(tmp_path / "a" / "scene.npz")
    clip = entries[2]
    assert clip.options == dict(
        fps=30.0, intrinsics="30,31,16,12", held_trajectory=str(tmp_path / "cup.csv")
    )
    assert clip.inputs == [str(tmp_path / "clip 7.mp4"), str(tmp_path / "cup.csv")]
    assert clip.line == 5


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "lists no recordings"),
        ("# only a comment\n", "lists no recordings"),
        ("a.npz colour=red\n", "line 1: expected key=value after the path with key one of"),
        ("a.npz fps=-3\n", "line 1: fps must be a positive number, got '-3'"),
        ("a.npz fps=nan\n", "fps must be a positive number"),
        ("a.npz name=x\nb.npz name=x\n", "lines 1 and 2: name 'x' twice"),
        ("a.npz name=../up\n", "not a portable file name"),
        (
            "a.npz name=" + "x" * 129 + "\n",
            "line 1: name 'xxxxxxxxxxxxxxxxxxxxxxxx'… is 129 characters",
        ),
        ("a.npz fps=3 fps=4\n", "fps given twice"),
        ("'unclosed.npz\n", "line 1: No closing quotation"),
    ],
)
def test_manifest_errors_name_the_line(tmp_path, text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace("[", r"\[")):
        parse_manifest(text, str(tmp_path))


def test_long_names_fit_a_file_system_with_room_for_the_outputs_copies(tmp_path):
    assert parse_manifest("a.npz name=" + "x" * 128 + "\n", str(tmp_path))[0].name == "x" * 128
    long = "r" * 240
    entries = parse_manifest(f"{long}a.npz\n{long}b.npz\n", str(tmp_path))
    names = [e.name for e in entries]
    assert all(len(n) == 128 for n in names) and names[0] != names[1]  # a digest keeps them apart
    assert names[0].startswith("r" * 100)


def test_manifest_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no manifest"):
        read_manifest(str(tmp_path / "none.txt"))
    bad = tmp_path / "bin.txt"
    bad.write_bytes(b"\xff\xfe\x00a")
    with pytest.raises(ValueError, match="not UTF-8"):
        read_manifest(str(bad))


def test_shares_are_disjoint_complete_and_deterministic():
    items = list(range(11))
    shares = [share(items, i, 3) for i in range(3)]
    assert sorted(sum(shares, [])) == items
    assert shares[1] == [1, 4, 7, 10] and share(items, 1, 3) == shares[1]
    with pytest.raises(ValueError, match="process 3 of 3"):
        share(items, 3, 3)


def test_fingerprints_trust_unchanged_stats_and_rehash_changed_ones(tmp_path):
    folder = tmp_path / "rec"
    (folder / "rgb").mkdir(parents=True)
    (folder / "rgb" / "0.png").write_bytes(b"abc")
    (folder / "depth.npy").write_bytes(b"0123")
    paths = [str(folder)]
    fp = fingerprint(paths)
    assert fp["bytes"] == 7 and len(fp["files"]) == 2
    assert same_inputs(fp, paths)
    os.utime(folder / "depth.npy", ns=(1, 1))  # touched: rehashed, same bytes
    assert same_inputs(fp, paths)
    (folder / "depth.npy").write_bytes(b"9999")  # same size, other bytes
    assert not same_inputs(fp, paths)
    (folder / "depth.npy").write_bytes(b"0123")
    (folder / "extra.txt").write_bytes(b"")
    assert not same_inputs(fp, paths)  # a file added
    assert not same_inputs(fp, [str(tmp_path / "gone")])
    # a recording renamed inside keeps nothing: names are hashed
    assert fingerprint([str(folder / "rgb")])["sha256"] != fingerprint([str(folder)])["sha256"]


def test_output_hashes(tmp_path):
    (tmp_path / "frames").mkdir()
    (tmp_path / "values.csv").write_text("a\n")
    (tmp_path / "frames" / "x.png").write_bytes(b"png")
    hashes = folder_hashes(str(tmp_path))
    assert set(hashes) == {"values.csv", "frames/x.png"}
    assert intact(str(tmp_path), hashes) is None
    (tmp_path / "frames" / "x.png").write_bytes(b"PNG")
    assert intact(str(tmp_path), hashes) == "frames/x.png has changed"
    os.unlink(tmp_path / "values.csv")
    assert intact(str(tmp_path), hashes) == "values.csv is missing"


def _decode(n):
    for i in range(n):
        yield (n, i)


def test_prefetcher_keeps_order_and_hands_over_failures():
    def opener(n):
        if n == 3:
            raise ValueError("cannot open 3")
        time.sleep(0.01 * (n % 2))  # out of order completion across the threads
        return n

    def decode(n):
        if n == 5:
            yield (5, 0)
            raise OSError("truncated")
        yield from _decode(n)

    got, errors = [], []
    for loaded in Prefetcher(list(range(1, 8)), opener, decode, workers=3, ahead=1):
        if loaded.error is not None:
            errors.append((loaded.item, str(loaded.error)))
            continue
        try:
            got.append([c for c in loaded.chunks()])
        except OSError as err:
            assert loaded.decode_failed
            errors.append((loaded.item, str(err)))
        else:
            assert not loaded.decode_failed
    assert errors == [(3, "cannot open 3"), (5, "truncated")]
    assert got == [list(_decode(n)) for n in (1, 2, 4, 6, 7)]


def test_prefetcher_is_bounded_and_stops():
    decoded = []
    lock = threading.Lock()

    def decode(n):
        for i in range(100):
            with lock:
                decoded.append((n, i))
            yield i

    loader = Prefetcher(list(range(50)), lambda n: n, decode, workers=2, ahead=3)
    first = next(iter(loader))
    time.sleep(0.3)  # the threads run ahead as far as they may
    with lock:
        ahead = len(decoded)
    # open at a time: 2 loaders + 1 consumer; each at most 3 waiting + 1 in hand
    assert ahead <= 3 * 4
    assert first.item == 0
    loader.stop()
    assert all(not t.is_alive() for t in loader._threads)


def test_prefetcher_with_several_consumers():
    loader = Prefetcher(list(range(20)), lambda n: n, _decode, workers=2, ahead=2, consumers=3)
    loader.start()
    seen, lock = [], threading.Lock()

    def consume():
        while (loaded := loader.take()) is not None:
            chunks = list(loaded.chunks())
            loaded.close()
            with lock:
                seen.append((loaded.item, chunks))

    threads = [threading.Thread(target=consume) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    loader.stop()
    assert sorted(seen) == [(n, list(_decode(n))) for n in range(20)]


def _cli(argv, capsys) -> tuple[int, str]:
    from jaxrisk.cli import main

    code = main(argv)
    return code, capsys.readouterr().err


def test_command_line_errors_are_one_line(tmp_path, capsys, monkeypatch):
    manifest = tmp_path / "m.txt"
    manifest.write_text("a.npz\n")
    base = ["batch", "--backbone", str(tmp_path / "dino"), "--manifest", str(manifest)]
    cases = [
        (["batch", "--backbone", "x", "--manifest", str(tmp_path / "no.txt"), "--out", "o"],
         "no manifest"),
        ([*base, "--out", str(manifest)], "exists and is not a directory"),
        ([*base, "--out", str(tmp_path / "o"), "--num-processes", "2", "--process-id", "2"],
         "not below --num-processes 2"),
    ]  # fmt: skip
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x").touch()
    cases.append(([*base, "--out", str(tmp_path / "junk")], "not a jaxrisk batch job"))
    for argv, message in cases:
        code, err = _cli(argv, capsys)
        assert code == 2 and err.startswith("error: ") and message in err, err
        assert err.count("\n") == 1 and "Traceback" not in err
    monkeypatch.setenv("JAXRISK_NUM_PROCESSES", "two")
    code, err = _cli([*base, "--out", str(tmp_path / "new")], capsys)
    assert code == 2 and "JAXRISK_NUM_PROCESSES='two': expected an integer" in err
