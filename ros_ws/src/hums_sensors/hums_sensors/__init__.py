"""HUMS sensor models: tip response, hub loads, fuselage accelerometers, tacho."""
