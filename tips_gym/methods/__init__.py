"""Layer 3, the teaching methods beside TIPS: D-COACH, tele-operation, the method registry."""
