"""The tokens file (pimech.tokens) and ``pimech token``: no token in clear text, bad lines named,
scopes ordered, and the CLI's one-line errors."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from pimech.tokens import TOKEN_PREFIX, TokenFileError, Tokens, add_token, digest_of, revoke_token


def run(*args, env=None):
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True, timeout=60,
                          env={**os.environ, **(env or {})})
    return proc.returncode, proc.stdout, proc.stderr


def test_a_new_token_is_stored_as_its_digest_only(tmp_path):
    path = tmp_path / "tokens"
    token = add_token(path, "write", "labeller")
    text = path.read_text()
    assert token.startswith(TOKEN_PREFIX) and len(token) > 40
    assert token not in text and text == f"write {digest_of(token)} labeller\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    other = add_token(path, "read", "dashboard")
    tokens = Tokens.read(path)
    assert tokens.find(token).name == "labeller" and tokens.find(other).scope == "read"
    assert tokens.find(token + "x") is None and tokens.find("") is None


def test_write_includes_read_and_not_the_other_way(tmp_path):
    path = tmp_path / "tokens"
    w, r = add_token(path, "write", "w"), add_token(path, "read", "r")
    tokens = Tokens.read(path)
    assert tokens.find(w).allows("read") and tokens.find(w).allows("write")
    assert tokens.find(r).allows("read") and not tokens.find(r).allows("write")


@pytest.mark.parametrize("line, message", [
    ("write abc labeller", "line 2: the second field must be a token's SHA-256"),
    (f"admin {'a' * 64} labeller", "line 2: scope must be one of read, write"),
    (f"read {'a' * 64}", "line 2: expected 'scope sha256 name', got 2 fields"),
    (f"read {'a' * 64} bad/name", "line 2: a name is 1 to 64"),
    (f"read {'b' * 64} first", "line 2: the token or the name 'first' is listed twice"),
])
def test_a_bad_line_is_named(tmp_path, line, message):
    path = tmp_path / "tokens"
    path.write_text(f"read {'a' * 64} first  # a comment\n{line}\n")
    with pytest.raises(TokenFileError, match=message):
        Tokens.read(path)


def test_comments_and_blank_lines_are_kept_by_revoke(tmp_path):
    path = tmp_path / "tokens"
    path.write_text("# who may call the service\n\n")
    path.chmod(0o640)
    a, b = add_token(path, "read", "a"), add_token(path, "write", "b")
    assert revoke_token(path, "a").name == "a"
    assert path.read_text().startswith("# who may call the service\n\n")
    tokens = Tokens.read(path)
    assert tokens.find(a) is None and tokens.find(b).name == "b"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640  # its mode is kept
    with pytest.raises(TokenFileError, match="no token named 'a'"):
        revoke_token(path, "a")


def test_the_cli_prints_the_token_once_and_lists_names_only(tmp_path):
    path = tmp_path / "tokens"
    code, out, err = run("token", "new", "--scope", "write", "--name", "labeller", "--tokens-file", str(path))
    token = out.strip()
    assert code == 0 and Tokens.read(path).find(token).name == "labeller"
    assert token not in err and "labeller" in err
    code, out, _ = run("token", "list", env={"PIMECH_TOKENS_FILE": str(path)})
    assert code == 0 and out == "write\tlabeller\n" and token not in out
    code, out, err = run("token", "new", "--scope", "read", "--name", "labeller", "--tokens-file", str(path))
    assert (code, out) == (2, "") and err.count("\n") == 1 and "listed already" in err
    code, _, err = run("token", "new", "--scope", "admin", "--name", "x", "--tokens-file", str(path))
    assert code == 2 and err.startswith("pimech: ") and err.count("\n") == 1
    code, _, err = run("token", "revoke", "--name", "labeller", "--tokens-file", str(path))
    assert code == 0 and Tokens.read(path).entries == ()
