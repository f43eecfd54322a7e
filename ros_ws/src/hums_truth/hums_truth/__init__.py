"""Rotor truth models (rigid articulated rotor with fuselage, elastic hingeless blade) and the truth node."""
