"""The world: the NAO model, scene building, physics backends and the sensing oracle."""
