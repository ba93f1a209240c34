"""The latent decoder of section 4.3: shapes, the image-size check, architecture, save/load."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

from mowm.config import ParamsError
from mowm.world_models.latent_decoder import (
    LatentDecoder,
    decoder_mse,
    load_latent_decoder,
    save_latent_decoder,
)

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.mark.parametrize(("grid", "channels", "size"), [(4, (16, 8, 8, 8), 64),
                                                        (2, (8, 8, 4, 4), 32), (2, (8,), 4)])
def test_shapes(grid: int, channels: tuple[int, ...], size: int) -> None:
    dec = LatentDecoder(grid, 12, channels, size)
    out = dec(torch.randn(3, grid * grid, 12))
    assert out.shape == (3, 3, size, size)
    assert float(out.min().detach()) >= 0.0 and float(out.max().detach()) <= 1.0
    assert dec(torch.randn(2, 5, grid * grid, 12)).shape == (2, 5, 3, size, size)
    with pytest.raises(ValueError, match="tokens must be"):
        dec(torch.randn(3, grid * grid + 1, 12))


def test_size_mismatch_names_the_keys() -> None:
    with pytest.raises(ParamsError, match=r"latent_decoder\.channels.*tokens\.grid 4.*128 px.*"
                                          r"clips\.image_size is 64"):
        LatentDecoder(4, 12, (16, 8, 8, 8, 8), 64)
    with pytest.raises(ParamsError, match="latent_decoder.channels"):
        LatentDecoder(4, 12, (), 4)


def test_four_upsampling_modules_of_transposed_conv_bn_relu() -> None:
    dec = LatentDecoder(4, 12, (16, 8, 8, 8), 64)
    assert len(dec.up) == 4
    for module, c in zip(dec.up, (16, 8, 8, 8), strict=True):
        conv, bn, relu = module
        assert isinstance(conv, nn.ConvTranspose2d) and conv.out_channels == c
        assert (conv.kernel_size, conv.stride, conv.padding) == ((4, 4), (2, 2), (1, 1))
        assert isinstance(bn, nn.BatchNorm2d) and isinstance(relu, nn.ReLU)
    assert isinstance(dec.out, nn.Conv2d) and dec.out.out_channels == 3


def test_token_grid_is_row_major() -> None:
    """Token i sits at (i // g, i % g): a change of one token moves mostly its quadrant."""
    torch.manual_seed(0)
    dec = LatentDecoder(2, 6, (4, 4), 8).eval()
    x = torch.randn(1, 4, 6)
    y = x.clone()
    y[0, 1] += 3.0  # row 0, column 1: the top-right quadrant
    with torch.no_grad():
        diff = (dec(x) - dec(y)).abs()[0].sum(0)
    quadrants = diff.view(2, 4, 2, 4).sum((1, 3))  # [row half, column half]
    assert int(quadrants.argmax()) == 1 and float(quadrants[0, 1]) > 2 * float(quadrants[1, 0])


def test_learns_and_round_trips(tmp_path: Path) -> None:
    torch.manual_seed(0)
    dec = LatentDecoder(2, 6, (8, 8), 8)
    tokens = torch.randn(32, 4, 6)
    target = torch.sigmoid(tokens.mean(-1)).view(32, 1, 2, 2).repeat_interleave(4, 2) \
        .repeat_interleave(4, 3).expand(-1, 3, -1, -1)
    opt = torch.optim.Adam(dec.parameters(), lr=1e-2)
    first = float(decoder_mse(dec(tokens), target).detach())
    for _ in range(60):
        loss = decoder_mse(dec(tokens), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.3 * first
    dec.set_token_stats(torch.zeros(6), torch.full((6,), 1.5))
    save_latent_decoder(dec, tmp_path, extra={"x": 1})
    back = load_latent_decoder(tmp_path)
    dec.eval()
    assert torch.allclose(back(tokens), dec(tokens))
    assert back.config_dict() == dec.config_dict()
