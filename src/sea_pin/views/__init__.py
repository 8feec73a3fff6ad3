"""Views: meshcat (:mod:`.meshcat`) and matplotlib (:mod:`.plotting`); not loaded by ``import sea_pin``."""
