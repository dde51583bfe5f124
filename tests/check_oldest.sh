#!/usr/bin/env bash
# Install the OLDEST versions that pyproject.toml declares (every ">=X" lower
# bound of the runtime and test dependencies pinned to "==X") in a fresh venv
# and run the test suite there. Run it by hand before changing a lower bound:
#     bash tests/check_oldest.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
python3 -m venv "$WORK/venv"
# shellcheck disable=SC1091
. "$WORK/venv/bin/activate"
python -m pip install --quiet --upgrade pip
python - > "$WORK/oldest.txt" <<'PY'
import re, sys, tomllib
with open("pyproject.toml", "rb") as f:
    project = tomllib.load(f)["project"]
deps = project["dependencies"] + project["optional-dependencies"]["test"]
for dep in deps:
    req, _, marker = dep.partition(";")
    if marker and "python_version<'3.11'" in marker.replace(" ", "") and sys.version_info >= (3, 11):
        continue
    m = re.match(r"^\s*([A-Za-z0-9_.\-]+)\s*>=\s*([^,\s]+)", req)
    if m:
        print(f"{m.group(1)}=={m.group(2)}")
PY
echo "oldest declared versions:"; sed 's/^/  /' "$WORK/oldest.txt"
pip install --prefer-binary -c "$WORK/oldest.txt" -e ".[test]"
python -m pip list --format=freeze | grep -iE -f <(cut -d= -f1 "$WORK/oldest.txt" | sed 's/^/^/;s/$/=/')
python -m pytest -p no:cacheprovider "$@"
