"""Verification code: analyses that check the controller and the plant, not bundled in the FMUs."""
