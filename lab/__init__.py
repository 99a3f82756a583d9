"""Lab code: training and analysis that the products (codec, encoder, decoder) never import."""
