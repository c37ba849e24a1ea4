"""Rule script of the figures: each figure in params.names, as PNG and PDF (outputs named
``<name>_png`` and ``<name>_pdf``), via granflow.study.pipeline.build_figure."""

import logging
import sys

from granflow.study import pipeline

sm = snakemake  # noqa: F821  (injected by Snakemake)
logging.basicConfig(filename=sm.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
sys.stderr = open(sm.log[0], "a")  # noqa: SIM115  (tracebacks go to the log too)
v_top = float(sm.wildcards.V) if "V" in sm.wildcards.keys() else float("nan")
inputs = dict(sm.input.items())
if "run" in inputs:
    inputs["run_dir"] = sm.params.run_dir
for name in sm.params.names:
    outputs = [sm.output[f"{name}_png"], sm.output[f"{name}_pdf"]]
    pipeline.build_figure(name, v_top, outputs, sm.config["analysis"], **inputs)
    logging.info("%s: %s", name, outputs)
