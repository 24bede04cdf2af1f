//! Field-by-field conversion between the bindings of two contract
//! releases: [`Conv`] and the `record!`/`variant!` macros that implement it
//! for types whose shape did not change.

/// Converts a value of one release's bindings into the other's. The
/// macros' expansions call `.conv()`, so a module using them imports this
/// trait.
pub(crate) trait Conv<T> {
    fn conv(self) -> T;
}

macro_rules! identity {
    ($($t:ty),* $(,)?) => {
        $(impl Conv<$t> for $t {
            #[inline]
            fn conv(self) -> $t {
                self
            }
        })*
    };
}

identity!(String, bool, u8, u16, u32, u64, f64, ());

impl<A: Conv<B>, B> Conv<Vec<B>> for Vec<A> {
    fn conv(self) -> Vec<B> {
        self.into_iter().map(Conv::conv).collect()
    }
}

impl<A: Conv<B>, B> Conv<Option<B>> for Option<A> {
    fn conv(self) -> Option<B> {
        self.map(Conv::conv)
    }
}

impl<A: Conv<B>, B, E: Conv<F>, F> Conv<Result<B, F>> for Result<A, E> {
    fn conv(self) -> Result<B, F> {
        self.map(Conv::conv).map_err(Conv::conv)
    }
}

/// `record!(a::A => b::B { field, … })`: `B { field: a.field.conv(), … }`.
macro_rules! record {
    ($fa:ident $(:: $fr:ident)* => $ta:ident $(:: $tr:ident)* { $($f:ident),* $(,)? }) => {
        impl $crate::compat::conv::Conv<$ta $(:: $tr)*> for $fa $(:: $fr)* {
            fn conv(self) -> $ta $(:: $tr)* {
                $ta $(:: $tr)* { $($f: self.$f.conv()),* }
            }
        }
    };
}

/// `variant!(a::A => b::B { Case(x), Unit, … })`: the same case, its
/// payload converted.
macro_rules! variant {
    ($from:ty => $to:ty { $($case:ident $(($x:ident))?),* $(,)? }) => {
        impl $crate::compat::conv::Conv<$to> for $from {
            fn conv(self) -> $to {
                type From = $from;
                type To = $to;
                match self {
                    $(From::$case $(($x))? => To::$case $(($x.conv()))?),*
                }
            }
        }
    };
}

pub(crate) use {record, variant};
