"""bench peers."""
