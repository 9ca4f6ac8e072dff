"""Train the CAE a paper-density run on the default bed uses, and ship it in the package.

    python scripts/ship_cae.py

Prepares the inputs exactly as ``lettuce-agent run`` (config ``paper``) does: the default
bed's 5 mm scan, then the ``fast`` CAE trained for the paper's 50 epochs (batch 16) and cached
as any run's CAE (resumable; about 25 min on 2 quiet cores, much longer beside other work).
Then writes its float32 weights and metadata to agent/networks/shipped/, where runs whose
image set has the same content digest and whose CAE settings are the same find it.
"""

from __future__ import annotations

from agent.networks.shipped_cae import SHIPPED_CAE_DIR, ship_cae
from agent.runs.config import load_config
from agent.runs.run_inputs import cae_preset
from agent.runs.shipped_inputs import LocalInputs
from lettuce_mj.files import arrays_sha256

NAME = "default-bed-scan5mm"


def main() -> None:
    config = load_config("paper", {"cae.shipped": False, "cae.preset": "fast"})
    inputs = LocalInputs()
    sim = inputs.simulator(config, True)
    try:
        images = inputs.images(config, sim, True)
    finally:
        sim.close()
    (cae,) = inputs.caes(config, images, True)
    digest = arrays_sha256(images.gray, images.positions_mm)
    name = f"{NAME}-{cae_preset(config)}-e{config.cae.epochs}-b{config.cae.batch_size}"
    path = ship_cae(cae.checkpoint_path, digest, name, "python scripts/ship_cae.py", SHIPPED_CAE_DIR)
    print(f"shipped {path} ({path.stat().st_size / 1e6:.1f} MB), image set {digest[:16]}")


if __name__ == "__main__":
    main()
