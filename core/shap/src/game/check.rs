//! Validation of the inputs of a game: the network, the state and the background.

use crate::background::check_finite;
use crate::{BackgroundSet, ShapError};
use rlshap_nn::{Mlp, Scalar};

/// Checks that `net` is a usable scalar network: layers chain, one output, finite parameters.
pub fn check_mlp<T: Scalar>(net: &Mlp<T>) -> Result<(), ShapError> {
    let bad = |m: String| Err(ShapError::BadNetwork(m));
    if net.layers.is_empty() {
        return bad("has no layers".into());
    }
    for (l, pair) in net.layers.windows(2).enumerate() {
        if pair[0].n_out() != pair[1].n_in() {
            return bad(format!(
                "layer {l} has {} outputs but layer {} takes {} inputs",
                pair[0].n_out(),
                l + 1,
                pair[1].n_in()
            ));
        }
    }
    for (l, layer) in net.layers.iter().enumerate() {
        if layer.bias.len() != layer.n_out() {
            return bad(format!("layer {l}: bias length differs from its outputs"));
        }
        let finite = layer
            .weight
            .iter()
            .chain(layer.bias.iter())
            .all(|v| v.to_f64().is_finite());
        if !finite {
            return bad(format!("layer {l} has a NaN or infinite parameter"));
        }
    }
    if net.n_outputs() != 1 {
        return bad(format!(
            "has {} outputs; SHAP explains one scalar output",
            net.n_outputs()
        ));
    }
    if net.n_inputs() == 0 {
        return bad("takes no inputs".into());
    }
    Ok(())
}

/// Checks a state against the model's input count.
pub(crate) fn check_state(x: &[f64], n_features: usize) -> Result<(), ShapError> {
    if x.len() != n_features {
        return Err(ShapError::FeatureCount {
            what: "the state",
            got: x.len(),
            want: n_features,
        });
    }
    check_finite("state", x, n_features)
}

/// Checks the background against the model's input count.
pub(crate) fn check_background(bg: &BackgroundSet, n_inputs: usize) -> Result<(), ShapError> {
    if bg.n_features() != n_inputs {
        return Err(ShapError::FeatureCount {
            what: "the background",
            got: bg.n_features(),
            want: n_inputs,
        });
    }
    Ok(())
}
