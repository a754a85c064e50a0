"""``vertex_origin``: the vertex head regresses positions in the input ("image", the paper's) or offsets from each
output cell's centre ("cell"); the output means the same either way."""
import pytest
import torch

from centerloc3d.model import CenterLoc3D
from centerloc3d.model.heads import CenterLoc3DHeads, cell_positions


def test_cell_positions_are_the_cell_centres_normalised_to_the_input():
    uv = cell_positions(torch.zeros(2, 5, 2, 4, dtype=torch.float64))
    assert uv.shape == (1, 16, 2, 4) and uv.dtype == torch.float64
    # a 2 x 4 map of an input 4 * 4 = 16 px wide and 8 px high: the cell (x, y) has its centre at (4 x + 2, 4 y + 2) px
    for x in range(4):
        for y in range(2):
            expected = [(4 * x + 2) / 16, (4 * y + 2) / 8] * 8
            assert uv[0, :, y, x].tolist() == pytest.approx(expected)


def _heads(origin):
    torch.manual_seed(0)
    return CenterLoc3DHeads(in_channels=8, head_channels=8, vertex_origin=origin).eval()


def test_the_cell_head_adds_the_cell_positions_to_the_same_convolution():
    image, cell = _heads("image"), _heads("cell")
    x = torch.randn(1, 8, 6, 10)
    with torch.no_grad():
        a, b = image(x), cell(x)
    assert torch.allclose(b["vertex"] - a["vertex"], cell_positions(x).expand(1, 16, 6, 10), atol=1e-6)
    for name in ("heatmap", "offset", "size"):
        assert torch.equal(a[name], b[name])
    with torch.no_grad():  # a zero convolution: each cell's vertices all at its centre, or at the image's corner
        for heads in (image, cell):
            heads.vertex.out.weight.zero_()
            heads.vertex.out.bias.zero_()
        assert torch.equal(image(x)["vertex"], torch.zeros(1, 16, 6, 10))
        assert torch.allclose(cell(x)["vertex"], cell_positions(x).expand(1, 16, 6, 10))


def test_a_shifted_vehicle_asks_the_same_of_the_cell_heads_convolution():
    """Features shifted by k cells give, away from the borders, vertices shifted by exactly k cells with the
    "cell" origin; with the "image" origin the same vertices as before (the convolution cannot see where it is)."""
    x = torch.zeros(1, 8, 8, 16)
    x[:, :, 3:5, 4:6] = torch.randn(1, 8, 2, 2)
    k = 6
    shifted = torch.roll(x, shifts=k, dims=-1)
    for origin, expected_du in (("cell", k / 16), ("image", 0.0)):
        heads = _heads(origin)
        with torch.no_grad():
            before, after = heads(x)["vertex"][0, :, 4, 5], heads(shifted)["vertex"][0, :, 4, 5 + k]
        assert torch.allclose(after[0::2] - before[0::2], torch.full((8,), expected_du), atol=1e-6), origin
        assert torch.allclose(after[1::2], before[1::2], atol=1e-6), origin


def test_bad_origins_are_refused_naming_the_setting():
    with pytest.raises(ValueError, match="vertex_origin must be one of image, cell"):
        CenterLoc3D(backbone="resnet18", vertex_origin="pixel")
    assert CenterLoc3D.from_config({"backbone": "resnet18", "vertex_origin": "cell"}).heads.vertex_origin == "cell"


def test_under_bfloat16_autocast_the_cell_head_adds_in_float32():
    """The convolution runs in bfloat16, the cell positions are added in float32: the output is the float32 sum,
    finer than bfloat16 can hold a position near 1 (steps of 1/256 there)."""
    heads = _heads("cell")
    x = torch.randn(1, 8, 6, 10)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        raw = heads.vertex(x)
        out = heads(x)["vertex"]
    assert raw.dtype == torch.bfloat16 and out.dtype == torch.float32
    assert torch.equal(out, raw.float() + cell_positions(raw.float()))
    rounded = out.to(torch.bfloat16).float()
    assert (out - rounded).abs().max() > 1e-3  # what a bfloat16 sum would have lost
