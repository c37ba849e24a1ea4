"""Rule script of the figures: one figure (PNG and PDF) via granflow.study.pipeline."""

import logging
import sys

from granflow.study import pipeline

sm = snakemake  # noqa: F821  (injected by Snakemake)
logging.basicConfig(filename=sm.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
sys.stderr = open(sm.log[0], "a")  # noqa: SIM115  (tracebacks go to the log too)
name = sm.params.name
v_top = float(sm.wildcards.V) if "V" in sm.wildcards.keys() else float("nan")
inputs = dict(sm.input.items())
if "run" in inputs:
    inputs["run_dir"] = sm.params.run_dir
pipeline.build_figure(name, v_top, [sm.output.png, sm.output.pdf], sm.config["analysis"], **inputs)
