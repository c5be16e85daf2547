"""Test-only fakes (lossy UDP, the CLI on the fake bus); the hardware emulators live in spider_real.emulators."""
