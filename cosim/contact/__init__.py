"""Wheel-rail normal contact: penalty laws (compression only) and contact-loss bookkeeping."""

from cosim.contact.errors import ContactError
from cosim.contact.laws import (
    CONTACT_LAWS,
    HERTZ_PROFILES,
    ContactLaw,
    Hertz,
    LinearisedHertz,
    LinearPenalty,
    hertz_constant,
    make_contact_law,
)
from cosim.contact.loss import ContactLossEvent, ContactLossRecorder

__all__ = [
    "CONTACT_LAWS",
    "HERTZ_PROFILES",
    "ContactError",
    "ContactLaw",
    "ContactLossEvent",
    "ContactLossRecorder",
    "Hertz",
    "LinearPenalty",
    "LinearisedHertz",
    "hertz_constant",
    "make_contact_law",
]
