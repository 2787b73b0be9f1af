#!/usr/bin/env bash
# Checks that ops/setup.sh builds the project's environment from nothing. In a scratch copy of
# the tree (the files git tracks or would track, so a file that setup needs but nobody committed
# is missing here too), with a Python that has none of the packages (a bare virtual environment
# put first on PATH as `python3`):
#   1. setup.sh succeeds, and `import secv`, `rerun --version` and `pytest --version` work from
#      the copy's .venv;
#   2. a second setup.sh installs nothing (nothing in .venv changes);
#   3. with one required package (pytest) taken out of ops/requirements.txt, the check of 1 fails;
#   4. a Python without the venv module is refused with a message naming python3-venv.
# The copy builds its crates into this tree's target/ (CARGO_TARGET_DIR), so the crates.io
# dependencies are compiled once, and installs the wheel this tree built, if it has one (below);
# pip's download cache, outside both trees, is shared too.
# Run by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
scratch=$(mktemp -d "${TMPDIR:-/tmp}/secv-check-setup.XXXXXX")
trap 'rm -rf "$scratch"' EXIT
say() { echo "ops/check-setup.sh: $*" >&2; }
die() {
  say "FAILED: $*"
  exit 1
}

# A Python that lacks every package the project needs.
real_python=$(command -v "${SECV_PYTHON:-python3}") || die "no python3 on PATH"
"$real_python" -m venv "$scratch/bare" || die "$real_python -m venv failed"
mkdir -p "$scratch/bin"
ln -s "$scratch/bare/bin/python3" "$scratch/bin/python3"
export PATH="$scratch/bin:$PATH"
unset SECV_PYTHON
if python3 -m pip show mcap >/dev/null 2>&1; then
  die "the bare Python still has mcap: the check would prove nothing"
fi

copy=$scratch/tree
mkdir "$copy"
git ls-files -z --cached --others --exclude-standard | while IFS= read -r -d '' f; do
  [ -e "$f" ] && printf '%s\0' "$f"
done | (tar --null -T - -cf - | tar -C "$copy" -xf -)
export CARGO_TARGET_DIR="$repo/target"
# The wheel this tree built (ops/test.sh), when there is one, is the copy's: the copy holds the
# same files, and building it again there compiled the workspace's crates a second time (their
# paths differ) to prove no more than the tree's own build did.
wheel=$(ls "$repo"/target/wheels/secv-*-abi3-*.whl 2>/dev/null | head -1 || true)
if [ -n "$wheel" ]; then
  export SECV_WHEEL=$wheel
  say "installing the tree's wheel $(basename "$wheel") in the copy"
fi

# What must work from the environment afterwards.
works() {
  "$1/.venv/bin/python" -c 'import secv, numpy, gymnasium, mcap' \
    && "$1/.venv/bin/rerun" --version \
    && "$1/.venv/bin/pytest" --version \
    && "$1/.venv/bin/maturin" --version
}

# 1. From nothing.
[ ! -e "$copy/.venv" ] || die "the copy has a .venv"
bash "$copy/ops/setup.sh" || die "ops/setup.sh failed on a fresh copy"
works "$copy" >/dev/null || die "after ops/setup.sh, import secv / rerun / pytest / maturin do not all work from .venv"
say "1/4 ok: a fresh .venv with secv, rerun, pytest and maturin"

# 2. Again: nothing installed.
touch "$scratch/mark"
sleep 1
bash "$copy/ops/setup.sh" || die "a second ops/setup.sh failed"
changed=$(find "$copy/.venv" -newer "$scratch/mark" | head -5)
[ -z "$changed" ] || die "a second ops/setup.sh changed .venv: $changed"
say "2/4 ok: a second run changes nothing in .venv"

# 3. A required package removed from the requirements: the check above must catch it.
awk '/^[A-Za-z0-9]/ { skip = ($0 ~ /^pytest==/) } !skip' "$copy/ops/requirements.txt" > "$scratch/req"
grep -q '^pytest==' "$scratch/req" && die "could not take pytest out of the requirements"
cp "$scratch/req" "$copy/ops/requirements.txt"
if bash "$copy/ops/setup.sh" >/dev/null 2>&1 && works "$copy" >/dev/null 2>&1; then
  die "with pytest removed from ops/requirements.txt, setup and its check still passed"
fi
say "3/4 ok: without pytest in the requirements the check fails"

# 4. A Python without the venv module.
cat > "$scratch/novenv" <<EOF
#!/bin/sh
case "\$*" in
  *"import venv"*) echo "ModuleNotFoundError: No module named 'venv'" >&2; exit 1 ;;
esac
exec "$real_python" "\$@"
EOF
chmod +x "$scratch/novenv"
rm -rf "$copy/.venv"
if msg=$(SECV_PYTHON="$scratch/novenv" bash "$copy/ops/setup.sh" --no-wheel 2>&1); then
  die "ops/setup.sh succeeded with a Python that has no venv module"
fi
echo "$msg" | grep -q "python3-venv" || die "without venv, ops/setup.sh did not name python3-venv: $msg"
say "4/4 ok: a Python without venv is refused, naming python3-venv"
