"""Manifest of the trained models for `roadpipe reconstruct` (rule models_manifest)."""
from pathlib import Path
from roadpipe.reconstruction import store
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    path = store.write_manifest(Path(outputs[0]).parent, params.assessment)
    print(f"wrote {path} for {len(inputs)} model files")


run(main, globals())
