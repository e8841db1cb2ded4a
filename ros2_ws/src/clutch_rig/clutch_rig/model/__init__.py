"""What a driveline is, as data (see ../shared/design/LAYOUT.md): for now the one table type."""
