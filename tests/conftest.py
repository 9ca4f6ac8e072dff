"""Shared fixtures: small real scenes and gantries (real MuJoCo, real offscreen rendering)."""

import signal

import pytest
from grbl_client import RTF, Client, ServerThread

from lettuce_mj.grbl.server import ServerConfig
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.scene import Marker, marker_scene

# A terminal gives Python its SIGINT handler; a job started in the background by a
# non-interactive shell (as CI may start the suite) inherits SIGINT ignored, and then neither
# the Ctrl-C tests (interrupt_main) nor the commands they start would see a KeyboardInterrupt.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def one_marker_scene():
    return marker_scene([Marker(x_mm=300.0, y_mm=400.0, radius_mm=20.0, height_mm=10.0)])


@pytest.fixture
def make_gantry(one_marker_scene):
    gantries = []

    def make(**config):
        gantry = Gantry(one_marker_scene, GantryConfig(**config))
        gantries.append(gantry)
        return gantry

    yield make
    for gantry in gantries:
        gantry.close()


@pytest.fixture(scope="session")
def assets(tmp_path_factory):
    """A 16 x 16 grid of the default bed (50 mm apart) and a fast CAE trained on it (30 epochs)."""
    from agent.networks.cae_train import CAETrainConfig, train_cae
    from agent.runs.config import SimulatorConfig
    from agent.runs.data import load_images, render_grid, save_images
    from agent.runs.run_inputs import make_simulator

    root = tmp_path_factory.mktemp("agent-assets")
    sim = make_simulator(SimulatorConfig(kind="live"))
    try:
        save_images(root / "images.npz", render_grid(sim, 50.0, progress=False))
    finally:
        sim.close()
    images = load_images(root / "images.npz")
    train_cae(images.gray, CAETrainConfig(epochs=30, batch_size=32), root / "cae", progress=False)
    return root


@pytest.fixture(scope="module")
def emulator():
    """A Grbl emulator (pseudo-terminal, TCP and camera) shared by a test module's tests."""
    thread = ServerThread(
        ServerConfig(realtime_factor=RTF, tcp=("127.0.0.1", 0), camera=("127.0.0.1", 0), image_size=(48, 64))
    )
    yield thread.server
    thread.stop()


@pytest.fixture
def grbl(emulator):
    """A client on an unlocked machine at rest at (0, 0, 0) with the parser reset."""
    client = Client(emulator.pty.path)
    client.reset()
    client.send("$X")
    if client.wait_idle() != (0.0, 0.0, 0.0):
        client.send("G90 G0 X0 Y0")
        client.wait_idle()
    client.reset()
    client.send("$X")
    yield client
    client.close()
