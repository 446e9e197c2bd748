#!/usr/bin/env bash
# Packages and disk size of a fresh virtual environment with one requirements file installed:
#   tools/install_size.sh requirements.txt
#   git show 345425e:requirements.txt > /tmp/req-345425e.txt && tools/install_size.sh /tmp/req-345425e.txt
# Prints "N packages, M MB"; the environment is made in a temporary directory and removed.
set -euo pipefail
requirements="${1:?usage: tools/install_size.sh REQUIREMENTS_FILE}"
[ -f "$requirements" ] || { echo "install_size: no file $requirements" >&2; exit 2; }
venv="$(mktemp -d)/venv"
trap 'rm -rf "$(dirname "$venv")"' EXIT
"${PYTHON:-python3}" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -r "$requirements"
echo "$("$venv/bin/python" -m pip list --format=freeze | wc -l) packages, $(du -sm "$venv" | cut -f1) MB"
