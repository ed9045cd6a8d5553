#!/usr/bin/env bash
# Regenerate the committed example and template workbooks after a change of the workbook layout.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="src${PYTHONPATH:+:$PYTHONPATH}"
python -m xlsim new workbook/model.xlsx --preset compact --cycle udds --force
for p in compact midsize; do python -m xlsim new "templates/$p.xlsx" --preset "$p" --cycle udds --force; done
for p in compact-icv midsize-icv; do python -m xlsim new "templates/$p.xlsx" --preset "$p" --cycle udds --force; done
