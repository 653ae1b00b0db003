"""The error hierarchy: one base, built-in bases kept, pickled whole."""

import pickle

import pytest

from reshadow import camera, io
from reshadow.errors import (
    DepthImageError,
    LightError,
    NegativeDepthError,
    OIIOError,
    ReshadowError,
    ViewMismatchError,
)
from reshadow.shadows import lights


@pytest.mark.parametrize(
    "cls, builtin",
    [
        (DepthImageError, ValueError),
        (NegativeDepthError, ValueError),
        (ViewMismatchError, ValueError),
        (LightError, ValueError),
        (OIIOError, RuntimeError),
    ],
)
def test_every_error_is_a_reshadow_error_and_its_builtin(cls, builtin):
    assert issubclass(cls, ReshadowError) and issubclass(cls, builtin)


def test_negative_depth_is_a_depth_image_error():
    assert issubclass(NegativeDepthError, DepthImageError)


def test_modules_re_export_the_same_classes():
    assert io.DepthImageError is DepthImageError
    assert io.NegativeDepthError is NegativeDepthError
    assert io.OIIOError is OIIOError
    assert camera.ViewMismatchError is ViewMismatchError
    assert lights.LightError is LightError


@pytest.mark.parametrize(
    "error, message",
    [
        (NegativeDepthError("a.exr", 3), "a.exr: 3 pixel(s) have negative depth"),
        (
            NegativeDepthError("b_z", 1, argument=True),
            "`b_z` has 1 pixel(s) with negative depth",
        ),
    ],
)
def test_negative_depth_message_and_pickle(error, message):
    assert str(error) == message
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is NegativeDepthError and str(back) == message
    assert (back.name, back.count, back.argument) == (
        error.name,
        error.count,
        error.argument,
    )
