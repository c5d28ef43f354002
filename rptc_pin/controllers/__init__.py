"""Tracking controllers: one file each, one interface (:class:`~rptc_pin.controllers.base.Controller`)."""

from .base import Controller, ControllerContext, Params, Reference

__all__ = ["Controller", "ControllerContext", "Params", "Reference"]
