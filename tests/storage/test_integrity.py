"""A bundle's integrity check reads only the files its ``meta.json`` lists, and refuses by
name anything else in the folder: each special file kind (none may hang a load), a link,
an unlisted file — through load_bundle, ``jaxrisk bundle info`` and ``jaxrisk prior set``
(which would otherwise copy it into a new sealed bundle)."""

import os
import signal
import socket

import pytest

from jaxrisk import load_bundle, save_bundle
from jaxrisk.cli import main


@pytest.fixture
def saved(tmp_path, bundle):
    save_bundle(tmp_path / "B", bundle, files={"train_report.json": '{"epochs": 3}\n'})
    return tmp_path / "B"


@pytest.fixture(autouse=True)
def no_hang():
    """A load that blocks (a FIFO opened for reading) fails the test instead of hanging."""

    def stop(*_):
        raise TimeoutError("the integrity check blocked")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def _fifo(path):
    os.mkfifo(path)


def _socket(path):
    here = os.getcwd()
    os.chdir(path.parent)  # a relative name: AF_UNIX paths are limited to 108 bytes
    try:
        s = socket.socket(socket.AF_UNIX)
        s.bind(path.name)
        s.close()
    finally:
        os.chdir(here)


def _device(path):
    try:
        os.mknod(path, 0o600 | 0o020000, os.makedev(1, 5))  # /dev/zero's numbers
    except (PermissionError, OSError) as err:
        pytest.skip(f"cannot make a device node here: {err}")


KINDS = {
    "a FIFO": _fifo,
    "a socket": _socket,
    "a character device": _device,
    "a symbolic link": lambda p: os.symlink("/dev/zero", p),
}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("where", ["notes", "arrays/extra.npy"])
def test_a_special_file_in_a_bundle_is_refused_by_name(saved, kind, where, capsys):
    KINDS[kind](saved / where)
    with pytest.raises(ValueError, match=f"holds {kind}, '{where}'"):
        load_bundle(saved)
    assert main(["bundle", "info", str(saved)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and where in err[0]


def test_a_link_to_a_listed_file_is_refused(saved, tmp_path):
    outside = tmp_path / "outside.json"
    outside.write_text((saved / "train_report.json").read_text())
    os.remove(saved / "train_report.json")
    os.symlink(outside, saved / "train_report.json")  # the same bytes, through a link
    with pytest.raises(ValueError, match="holds a symbolic link, 'train_report.json'"):
        load_bundle(saved)


@pytest.mark.parametrize("where", ["smuggled.txt", "arrays/smuggled.npy", "new/deep.bin"])
def test_an_unlisted_file_is_refused_and_never_copied(saved, where, tmp_path, capsys):
    (saved / where).parent.mkdir(exist_ok=True)
    (saved / where).write_text("not part of the bundle")
    with pytest.raises(ValueError, match=f"holds '{where}', which its meta.json does not list"):
        load_bundle(saved)
    out = tmp_path / "B2"
    argv = ["prior", "set", "--bundle", str(saved), "--held", "knife", "--scene", "laptop",
            "--rating", "1", "--reason", "cut", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and where in err[0]
    assert not out.exists()


def test_a_sound_bundle_still_loads_and_carries_its_files(saved, tmp_path, capsys):
    load_bundle(saved)
    out = tmp_path / "B2"
    argv = ["prior", "set", "--bundle", str(saved), "--held", "knife", "--scene", "laptop",
            "--rating", "1", "--reason", "cut", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    assert (out / "train_report.json").read_text() == '{"epochs": 3}\n'
    load_bundle(out)
