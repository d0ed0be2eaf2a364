"""The flight log: MCAP writer, reader and the JSON schemas of its channels."""
